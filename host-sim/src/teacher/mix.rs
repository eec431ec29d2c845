//! Mixtures of strategies: `mix:action=0.7,path-cost=0.3`.
//!
//! Two or more simulated strategies, each listed once, with probabilities in `[0, 1]` that sum
//! to 1 (within 1e-6). On every step one uniform number `u` in `[0, 1)` picks the first
//! strategy whose cumulative probability exceeds `u` (the last one if rounding leaves `u`
//! beyond them all).

use super::Strategy;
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
    pub fn parse(body: &str) -> Result<Self, String> {
        let body = body.trim();
        if body.is_empty() {
            return Err(
                "a mixture lists strategies with probabilities, e.g. mix:action=0.7,path-cost=0.3"
                    .into(),
            );
        }
        let mut parts: Vec<(Strategy, f64)> = Vec::new();
        for item in body.split(',') {
            let item = item.trim();
            let Some((name, p)) = item.split_once('=') else {
                return Err(format!(
                    "mixture part {item:?} needs the form STRATEGY=PROBABILITY, e.g. action=0.7"
                ));
            };
            let strategy: Strategy = name.trim().parse()?;
            let p: f64 = p
                .trim()
                .parse()
                .map_err(|_| format!("the probability of {name:?} ({p:?}) is not a number"))?;
            if !(0.0..=1.0).contains(&p) {
                return Err(format!(
                    "the probability of {name:?} must be in [0, 1], got {p}"
                ));
            }
            if parts.iter().any(|(s, _)| *s == strategy) {
                return Err(format!("{name:?} is listed twice in the mixture"));
            }
            parts.push((strategy, p));
        }
        if parts.len() < 2 {
            return Err("a mixture needs at least two strategies".into());
        }
        let sum: f64 = parts.iter().map(|(_, p)| p).sum();
        if (sum - 1.0).abs() > SUM_TOLERANCE {
            return Err(format!(
                "the mixture's probabilities must sum to 1, they sum to {sum}"
            ));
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
        let cases = [
            ("", "e.g. mix:"),
            ("action", "STRATEGY=PROBABILITY"),
            ("action=0.7", "at least two"),
            ("action=0.7,path-cost=0.2", "sum to 1, they sum to 0.8999"),
            ("action=x,path-cost=0.3", "is not a number"),
            ("action=1.5,path-cost=-0.5", "must be in [0, 1]"),
            ("action=0.5,action=0.5", "listed twice"),
            ("action=0.5,walk=0.5", "unknown teacher strategy \"walk\""),
            ("action=0.5,human=0.5", "cannot be mixed"),
        ];
        for (text, want) in cases {
            let e = Mixture::parse(text).unwrap_err();
            assert!(e.contains(want), "{text:?}: {e}");
            assert!(!e.contains('\n'));
        }
    }
}
