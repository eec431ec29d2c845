//! Mixtures of strategies: `mix:action=0.7,path-cost=0.3`.
//!
//! Two or more simulated strategies, each listed once, with probabilities in `[0, 1]` that sum
//! to 1 (within 1e-6). On every step one uniform number `u` in `[0, 1)` picks the first
//! strategy whose cumulative probability exceeds `u` (the last one if rounding leaves `u`
//! beyond them all).

use super::{SpecError, Strategy};
use std::fmt;

/// How far the probabilities of a mixture may sum away from 1.
pub const SUM_TOLERANCE: f64 = 1e-6;

/// A checked mixture of strategies.
#[derive(Clone, Debug, PartialEq)]
pub struct Mixture {
    parts: Vec<(Strategy, f64)>,
}

impl Mixture {
    /// Parses the text after `mix:`.
    pub fn parse(body: &str) -> Result<Self, SpecError> {
        let body = body.trim();
        if body.is_empty() {
            return Err(SpecError::EmptyMixture);
        }
        let mut parts: Vec<(Strategy, f64)> = Vec::new();
        for item in body.split(',') {
            let item = item.trim();
            let Some((name, p)) = item.split_once('=') else {
                return Err(SpecError::MixturePart {
                    part: item.to_string(),
                });
            };
            let strategy: Strategy = name.trim().parse()?;
            let p: f64 = p
                .trim()
                .parse()
                .map_err(|_| SpecError::ProbabilityNotNumber {
                    name: name.to_string(),
                    text: p.to_string(),
                })?;
            if !(0.0..=1.0).contains(&p) {
                return Err(SpecError::ProbabilityRange {
                    name: name.to_string(),
                    p,
                });
            }
            if parts.iter().any(|(s, _)| *s == strategy) {
                return Err(SpecError::ListedTwice {
                    name: name.to_string(),
                });
            }
            parts.push((strategy, p));
        }
        if parts.len() < 2 {
            return Err(SpecError::TooFewStrategies);
        }
        let sum: f64 = parts.iter().map(|(_, p)| p).sum();
        if (sum - 1.0).abs() > SUM_TOLERANCE {
            return Err(SpecError::Sum { sum });
        }
        Ok(Mixture { parts })
    }

    /// The strategies and their probabilities, in the order written.
    pub fn parts(&self) -> &[(Strategy, f64)] {
        &self.parts
    }

    /// The strategy picked by a uniform number `u` in `[0, 1)`.
    pub fn pick(&self, u: f64) -> Strategy {
        let mut acc = 0.0;
        for &(s, p) in &self.parts {
            acc += p;
            if u < acc {
                return s;
            }
        }
        // Rounding: the probabilities sum to slightly below 1. Take the last one with p > 0.
        self.parts
            .iter()
            .rev()
            .find(|(_, p)| *p > 0.0)
            .map_or(self.parts[0].0, |(s, _)| *s)
    }
}

impl fmt::Display for Mixture {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("mix:")?;
        for (i, (s, p)) in self.parts.iter().enumerate() {
            if i > 0 {
                f.write_str(",")?;
            }
            write!(f, "{s}={p}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_picks() {
        let m = Mixture::parse("action=0.7, path-cost=0.3").unwrap();
        assert_eq!(
            m.parts(),
            &[(Strategy::Action, 0.7), (Strategy::PathCost, 0.3)]
        );
        assert_eq!(m.pick(0.0), Strategy::Action);
        assert_eq!(m.pick(0.69), Strategy::Action);
        assert_eq!(m.pick(0.71), Strategy::PathCost);
        assert_eq!(m.pick(0.999_999_999), Strategy::PathCost);
        assert_eq!(m.to_string(), "mix:action=0.7,path-cost=0.3");
        let three = Mixture::parse("action=0.5,advantage=0.25,policy-advantage=0.25").unwrap();
        assert_eq!(three.pick(0.8), Strategy::PolicyAdvantage);
        // A zero-probability part is never picked, even by rounding.
        let z = Mixture::parse("action=1,path-cost=0").unwrap();
        assert_eq!(z.pick(0.999_999_999_9), Strategy::Action);
    }

    #[test]
    fn errors_say_what_is_wrong() {
        let s = String::from;
        let cases = [
            ("", SpecError::EmptyMixture, "e.g. mix:"),
            (
                "action",
                SpecError::MixturePart { part: s("action") },
                "STRATEGY=PROBABILITY",
            ),
            ("action=0.7", SpecError::TooFewStrategies, "at least two"),
            (
                "action=x,path-cost=0.3",
                SpecError::ProbabilityNotNumber {
                    name: s("action"),
                    text: s("x"),
                },
                "is not a number",
            ),
            (
                "action=1.5,path-cost=-0.5",
                SpecError::ProbabilityRange {
                    name: s("action"),
                    p: 1.5,
                },
                "must be in [0, 1]",
            ),
            (
                "action=0.5,action=0.5",
                SpecError::ListedTwice { name: s("action") },
                "listed twice",
            ),
            (
                "action=0.5,walk=0.5",
                SpecError::UnknownStrategy { name: s("walk") },
                "unknown teacher strategy \"walk\"",
            ),
            (
                "action=0.5,human=0.5",
                SpecError::HumanInMixture,
                "cannot be mixed",
            ),
            (
                "web=0.5,path-cost=0.5",
                SpecError::HumanInMixture,
                "cannot be mixed",
            ),
        ];
        for (text, want, words) in cases {
            let e = Mixture::parse(text).unwrap_err();
            assert_eq!(e, want, "{text:?}");
            let e = e.to_string();
            assert!(e.contains(words), "{text:?}: {e}");
            assert!(!e.contains('\n'));
        }
        let e = Mixture::parse("action=0.7,path-cost=0.2").unwrap_err();
        assert!(
            matches!(e, SpecError::Sum { sum } if (sum - 0.9).abs() < 1e-9),
            "{e}"
        );
        assert!(e.to_string().ends_with("sum to 1, they sum to 0.9"), "{e}");
        let e = Mixture::parse("action=0.25,path-cost=0.5").unwrap_err();
        assert!(e.to_string().ends_with("they sum to 0.75"), "{e}");
    }
}
