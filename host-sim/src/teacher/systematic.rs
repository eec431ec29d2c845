//! Teachers that choose the kind of feedback by a rule, not at random (docs/model.md, "The
//! teachers"): people "display systematic choice patterns", and a mixture's coin is not one.
//!
//! Each rule picks, on every step it is asked, between two of the plain strategies: `action`
//! (instruct the cheapest action by path cost) and `path-cost` (score the announced action by
//! its ranked path cost). The rule draws nothing from the random stream; noise, if any, then
//! applies to the picked strategy as to a plain one.
//!
//! * `correct-mistakes`: score the announced action when it is one of the cheapest actions
//!   (its path cost `d(a)` is the state's minimum), instruct otherwise;
//! * `instruct-first:K`: instruct in the first `K` episodes of the run, score afterwards;
//! * `evaluate-then-instruct`: score, but instruct at a state where the teacher's last
//!   feedback was a negative score (the memory spans episodes; an instruction clears it).

use super::SpecError;
use super::path_cost::PathCosts;
use super::{Feedback, Strategy, View};
use std::fmt;

/// A rule for choosing between instructing and scoring.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// `correct-mistakes`.
    CorrectMistakes,
    /// `instruct-first:K`.
    InstructFirst(usize),
    /// `evaluate-then-instruct`.
    EvaluateThenInstruct,
}

/// The rules' names, for help and error messages.
pub const RULE_NAMES: &str = "correct-mistakes, instruct-first:K, evaluate-then-instruct";

impl Rule {
    /// The rule named `text`, `None` if it names none; `instruct-first:` with something that is
    /// not a whole number is an error.
    pub fn parse(text: &str) -> Result<Option<Rule>, SpecError> {
        Ok(Some(match text {
            "correct-mistakes" => Rule::CorrectMistakes,
            "evaluate-then-instruct" => Rule::EvaluateThenInstruct,
            _ => match text.strip_prefix("instruct-first:") {
                Some(k) => {
                    Rule::InstructFirst(k.trim().parse().map_err(|_| SpecError::InstructFirst {
                        text: k.to_string(),
                    })?)
                }
                None => return Ok(None),
            },
        }))
    }
}

impl fmt::Display for Rule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Rule::CorrectMistakes => f.write_str("correct-mistakes"),
            Rule::InstructFirst(k) => write!(f, "instruct-first:{k}"),
            Rule::EvaluateThenInstruct => f.write_str("evaluate-then-instruct"),
        }
    }
}

/// A rule and the memory it needs (per state: was the last feedback a negative score).
#[derive(Clone, Debug)]
pub struct Chooser {
    rule: Rule,
    scolded: Vec<bool>,
}

impl Chooser {
    /// A chooser that remembers nothing yet.
    pub fn new(rule: Rule) -> Self {
        Chooser {
            rule,
            scolded: Vec::new(),
        }
    }

    /// The strategy the rule picks at `view`.
    pub fn pick(&self, view: &View<'_>, path: &PathCosts) -> Strategy {
        let s = view.state;
        let instruct = match self.rule {
            Rule::CorrectMistakes => {
                let d = path.d(s);
                let best = d.iter().copied().min().unwrap_or(u32::MAX);
                d[view.announced.index()] != best
            }
            Rule::InstructFirst(k) => view.episode < k,
            Rule::EvaluateThenInstruct => self.scolded.get(s).copied().unwrap_or(false),
        };
        if instruct {
            Strategy::Action
        } else {
            Strategy::PathCost
        }
    }

    /// Remembers what was given at `s` (after noise: the rule reacts to what the learner got).
    pub fn gave(&mut self, s: usize, feedback: Feedback) {
        if self.rule != Rule::EvaluateThenInstruct {
            return;
        }
        if self.scolded.len() <= s {
            self.scolded.resize(s + 1, false);
        }
        self.scolded[s] = matches!(feedback, Feedback::Score { value } if value < 0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_print_back() {
        for text in [
            "correct-mistakes",
            "instruct-first:10",
            "evaluate-then-instruct",
        ] {
            let rule = Rule::parse(text).unwrap().unwrap();
            assert_eq!(rule.to_string(), text);
        }
        assert_eq!(Rule::parse("action").unwrap(), None);
        let e = Rule::parse("instruct-first:ten").unwrap_err();
        assert!(e.to_string().contains("\"ten\""), "{e}");
    }
}
