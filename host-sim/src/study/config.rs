//! The study file: a TOML description of a user study, read and checked as a whole before
//! anything is served or written (docs/study.md documents every key).
//!
//! Every table refuses keys it does not know (a misspelt key is an error, never silently
//! ignored), and every value is checked: the worlds load, the runs are valid
//! ([`RunOptions::check`]), the teacher options and feedback kinds are known, condition names,
//! participant codes and questionnaire item ids are unique, and every Likert scale has a
//! lowest value below its highest.

use crate::run::{RunError, RunOptions};
pub use crate::teacher::web::Offered;
use crate::world_spec::{WorldError, load_world};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The teacher options a condition may name (as `train`'s switches of the same names do).
pub const TEACHER_OPTIONS: [&str; 3] = ["follow-instructions", "request-feedback", "prepopulate"];

/// The feedback kinds a condition may offer on the page.
pub const FEEDBACK_KINDS: [&str; 2] = ["instruction", "score"];

/// The longest participant code (letters, digits, `-` and `_`).
pub const MAX_CODE: usize = 32;

/// Why a study file cannot be used; each says what to change.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The file cannot be read.
    #[error("cannot read the study file {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The text is not TOML of a study (an unknown key among others), as one line.
    #[error("{0}")]
    Toml(String),
    /// No `[[condition]]`.
    #[error("the study lists no [[condition]]")]
    NoConditions,
    /// Two conditions with one name.
    #[error("two conditions are named {name:?}: give each condition its own name")]
    DuplicateCondition {
        /// The name.
        name: String,
    },
    /// A condition names a teacher option that does not exist.
    #[error(
        "condition {condition:?}: unknown teacher option {option:?} (the options are follow-instructions, request-feedback, prepopulate)"
    )]
    UnknownOption {
        /// The condition.
        condition: String,
        /// The option as written.
        option: String,
    },
    /// A condition offers a feedback kind that does not exist.
    #[error(
        "condition {condition:?}: unknown feedback kind {kind:?} (the kinds are instruction, score)"
    )]
    UnknownFeedback {
        /// The condition.
        condition: String,
        /// The kind as written.
        kind: String,
    },
    /// A condition offers no feedback kind.
    #[error("condition {condition:?}: feedback offers nothing (list instruction, score or both)")]
    NoFeedback {
        /// The condition.
        condition: String,
    },
    /// A condition's world cannot be loaded.
    #[error("condition {condition:?}: {source}")]
    World {
        /// The condition.
        condition: String,
        /// Why.
        #[source]
        source: WorldError,
    },
    /// A condition's world declares features of its own: the page draws colour worlds only.
    #[error(
        "condition {condition:?}: the web page draws colour worlds only, not a world of declared features"
    )]
    DeclaredWorld {
        /// The condition.
        condition: String,
    },
    /// A condition's run is not valid (no episodes, no steps).
    #[error("condition {condition:?}: {source}")]
    Run {
        /// The condition.
        condition: String,
        /// Why.
        #[source]
        source: RunError,
    },
    /// A participant code listed twice.
    #[error(
        "participant code {code:?} is listed twice: each participant needs a code of their own"
    )]
    DuplicateCode {
        /// The code.
        code: String,
    },
    /// A participant code that is not 1 to 32 letters, digits, `-` or `_`.
    #[error(
        "participant code {code:?} is not 1 to 32 letters, digits, - or _ (a code names a participant without naming the person)"
    )]
    BadCode {
        /// The code.
        code: String,
    },
    /// Two questionnaire items with one id.
    #[error("two questionnaire items have the id {id:?}: give each item its own id")]
    DuplicateItem {
        /// The id.
        id: String,
    },
    /// An item whose keys do not fit its kind.
    #[error("questionnaire item {id:?}: {why}")]
    BadItem {
        /// The item.
        id: String,
        /// What is wrong.
        why: &'static str,
    },
}

/// How participants are assigned to conditions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Assignment {
    /// Between subjects: the `k`-th participant to arrive (from 0) gets condition `k mod n`,
    /// so that the conditions stay balanced in order of arrival.
    Arrival,
    /// Within subjects: every participant teaches every condition, one block each, in the
    /// order of a row of a balanced Latin square ([`super::assign`]).
    LatinSquare,
}

/// How a condition's runs are seeded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SeedRule {
    /// Every participant's run has the condition's `seed`.
    Same,
    /// Participant `k` (from 0, in order of arrival) has `seed + k`.
    PerParticipant,
}

/// The kind of a questionnaire item, as the file names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ItemKind {
    /// A Likert scale: a whole number from `min` to `max`.
    Likert,
    /// Free text, at most `max_chars` characters.
    Text,
}

/// The texts the pages show.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Texts {
    /// The start page's welcome.
    #[serde(default)]
    pub welcome: String,
    /// The consent text: the participant agrees to it before anything is taught.
    #[serde(default)]
    pub consent: String,
    /// How to teach, shown before the first block.
    #[serde(default)]
    pub instructions: String,
    /// Shown when everything is done.
    #[serde(default)]
    pub thanks: String,
}

/// Who may take part.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Participants {
    /// The codes participants may enter on the start page (none listed: any new code).
    #[serde(default)]
    pub codes: Vec<String>,
}

/// One questionnaire item.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Item {
    /// Its id: the key of the answer in the log and the column in the report.
    pub id: String,
    /// The question.
    pub text: String,
    /// Likert or free text.
    pub kind: ItemKind,
    /// A Likert scale's lowest value.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<i64>,
    /// A Likert scale's highest value.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<i64>,
    /// The label of a Likert scale's lowest value.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub low: String,
    /// The label of a Likert scale's highest value.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub high: String,
    /// A free-text item's longest answer, in characters (default 2000).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_chars: Option<usize>,
    /// Whether the item may be left unanswered (default false).
    #[serde(default)]
    pub optional: bool,
}

/// A free-text answer's length limit when the item gives none.
pub const DEFAULT_MAX_CHARS: usize = 2000;

/// One answer to an item, checked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Response {
    /// A Likert value.
    Likert(i64),
    /// A free-text answer.
    Text(String),
}

/// Why an answer to an item is refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AnswerError {
    /// A Likert answer outside the scale, or not a whole number.
    #[error("{id}: an answer is a whole number from {min} to {max}, not {given}")]
    OutOfRange {
        /// The item.
        id: String,
        /// The lowest value.
        min: i64,
        /// The highest value.
        max: i64,
        /// What was sent, as JSON.
        given: String,
    },
    /// A free-text answer that is too long or not text.
    #[error("{id}: an answer is text of at most {max_chars} characters")]
    BadText {
        /// The item.
        id: String,
        /// The limit.
        max_chars: usize,
    },
    /// A required item left unanswered.
    #[error("{id}: this question needs an answer")]
    Missing {
        /// The item.
        id: String,
    },
    /// An answer to an item the questionnaire does not have.
    #[error("{id}: the questionnaire has no such question")]
    Unknown {
        /// The id sent.
        id: String,
    },
}

impl Item {
    /// The Likert scale's `(min, max)`, for a Likert item.
    pub fn scale(&self) -> Option<(i64, i64)> {
        match self.kind {
            ItemKind::Likert => Some((self.min.unwrap_or(1), self.max.unwrap_or(7))),
            ItemKind::Text => None,
        }
    }

    /// `given` (JSON) as an answer to this item, or why it is not one.
    pub fn check(&self, given: &serde_json::Value) -> Result<Response, AnswerError> {
        match self.kind {
            ItemKind::Likert => {
                let (min, max) = self.scale().unwrap_or((1, 7));
                match given.as_i64() {
                    Some(v) if (min..=max).contains(&v) => Ok(Response::Likert(v)),
                    _ => Err(AnswerError::OutOfRange {
                        id: self.id.clone(),
                        min,
                        max,
                        given: given.to_string(),
                    }),
                }
            }
            ItemKind::Text => {
                let max_chars = self.max_chars.unwrap_or(DEFAULT_MAX_CHARS);
                match given.as_str() {
                    Some(t) if t.chars().count() <= max_chars => Ok(Response::Text(t.to_string())),
                    _ => Err(AnswerError::BadText {
                        id: self.id.clone(),
                        max_chars,
                    }),
                }
            }
        }
    }

    fn validate(&self) -> Result<(), StudyError> {
        let bad = |why| {
            Err(StudyError::BadItem {
                id: self.id.clone(),
                why,
            })
        };
        if self.id.is_empty()
            || !self
                .id
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_')
        {
            return bad("an id is letters, digits and _ (it is a CSV column)");
        }
        match self.kind {
            ItemKind::Likert => {
                if self.max_chars.is_some() {
                    return bad("max_chars is for text items, not likert");
                }
                let (min, max) = self.scale().unwrap_or((1, 7));
                if min >= max {
                    return bad("a likert scale needs min below max");
                }
                if max - min > 100 {
                    return bad("a likert scale has at most 101 points");
                }
            }
            ItemKind::Text => {
                if self.min.is_some() || self.max.is_some() || !self.low.is_empty() {
                    return bad("min, max, low and high are for likert items, not text");
                }
                if !self.high.is_empty() || self.max_chars == Some(0) {
                    return bad("a text item takes max_chars of at least 1, and no high");
                }
            }
        }
        Ok(())
    }
}

/// Checks `answers` (item id to JSON value) against `items`: every answer is to an item and
/// in its range, every required item is answered. The checked answers, in `items`' order.
pub fn check_answers(
    items: &[Item],
    answers: &serde_json::Map<String, serde_json::Value>,
) -> Result<Vec<(String, Response)>, AnswerError> {
    if let Some(id) = answers.keys().find(|k| !items.iter().any(|i| &i.id == *k)) {
        return Err(AnswerError::Unknown { id: id.clone() });
    }
    let mut out = Vec::new();
    for item in items {
        match answers.get(&item.id) {
            None | Some(serde_json::Value::Null) if item.optional => {}
            None | Some(serde_json::Value::Null) => {
                return Err(AnswerError::Missing {
                    id: item.id.clone(),
                });
            }
            Some(serde_json::Value::String(s)) if s.is_empty() && item.optional => {}
            Some(v) => out.push((item.id.clone(), item.check(v)?)),
        }
    }
    Ok(out)
}

/// The questionnaires.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Questionnaires {
    /// Asked after every episode.
    #[serde(default)]
    pub episode: Vec<Item>,
    /// Asked once, after the last block.
    #[serde(default)]
    pub end: Vec<Item>,
}

/// One condition as the file writes it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConditionFile {
    /// Its name (unique; the report's label).
    pub name: String,
    /// The world (`builtin:1`, `random:RxC:SEED` or a world file).
    #[serde(default = "default_world")]
    pub world: String,
    /// Teacher options ([`TEACHER_OPTIONS`]).
    #[serde(default)]
    pub teacher: Vec<String>,
    /// The feedback kinds the page offers ([`FEEDBACK_KINDS`]; default both).
    #[serde(default = "default_feedback")]
    pub feedback: Vec<String>,
    /// Episodes per block.
    pub episodes: usize,
    /// Steps per episode at most.
    #[serde(default = "default_max_steps")]
    pub max_steps: usize,
    /// The seed (with `seed_rule`, the first participant's).
    #[serde(default)]
    pub seed: u64,
    /// How each participant's seed follows from `seed`.
    #[serde(default = "default_seed_rule")]
    pub seed_rule: SeedRule,
}

fn default_world() -> String {
    "builtin:1".into()
}

fn default_feedback() -> Vec<String> {
    FEEDBACK_KINDS.iter().map(|s| s.to_string()).collect()
}

fn default_max_steps() -> usize {
    crate::run::MAX_STEPS
}

fn default_seed_rule() -> SeedRule {
    SeedRule::PerParticipant
}

/// The file as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StudyFile {
    title: String,
    assignment: Assignment,
    #[serde(default)]
    texts: Texts,
    #[serde(default)]
    participants: Participants,
    #[serde(default)]
    condition: Vec<ConditionFile>,
    #[serde(default)]
    questionnaire: Questionnaires,
}

/// A checked condition.
#[derive(Clone, Debug)]
pub struct Condition {
    /// As written.
    pub file: ConditionFile,
    /// The feedback the page takes.
    pub offered: Offered,
    /// The run of the first participant (seed `file.seed`).
    run: RunOptions,
}

impl Condition {
    /// Its name.
    pub fn name(&self) -> &str {
        &self.file.name
    }

    /// The run of participant number `participant` (from 0, in order of arrival): the
    /// condition's, with the seed its rule gives (wrapping at `u64::MAX`).
    pub fn run_options(&self, participant: usize) -> RunOptions {
        let mut run = self.run.clone();
        if self.file.seed_rule == SeedRule::PerParticipant {
            run.seed = self.file.seed.wrapping_add(participant as u64);
        }
        run
    }
}

/// A checked study.
#[derive(Clone, Debug)]
pub struct Study {
    /// Its title.
    pub title: String,
    /// How participants are assigned.
    pub assignment: Assignment,
    /// The pages' texts.
    pub texts: Texts,
    /// The codes that may join (empty: any).
    pub codes: Vec<String>,
    /// The conditions, in the file's order.
    pub conditions: Vec<Condition>,
    /// The questionnaires.
    pub questionnaire: Questionnaires,
}

/// Whether `code` is a participant code: 1 to [`MAX_CODE`] letters, digits, `-` or `_`.
pub fn code_ok(code: &str) -> bool {
    (1..=MAX_CODE).contains(&code.len())
        && code
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

impl Study {
    /// Reads and checks the study file at `path`.
    pub fn load(path: &Path) -> Result<Study, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|source| StudyError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Study::from_toml(&text)
    }

    /// Parses and checks a study file's text.
    pub fn from_toml(text: &str) -> Result<Study, StudyError> {
        let f: StudyFile = toml::from_str(text)
            .map_err(|e| StudyError::Toml(crate::experiment::sweep::one_line(&e)))?;
        if f.condition.is_empty() {
            return Err(StudyError::NoConditions);
        }
        let mut names = BTreeSet::new();
        let mut conditions = Vec::new();
        for c in f.condition {
            if !names.insert(c.name.clone()) {
                return Err(StudyError::DuplicateCondition { name: c.name });
            }
            conditions.push(condition(c)?);
        }
        let mut codes = BTreeSet::new();
        for code in &f.participants.codes {
            if !code_ok(code) {
                return Err(StudyError::BadCode { code: code.clone() });
            }
            if !codes.insert(code.as_str()) {
                return Err(StudyError::DuplicateCode { code: code.clone() });
            }
        }
        let mut ids = BTreeSet::new();
        for item in f.questionnaire.episode.iter().chain(&f.questionnaire.end) {
            item.validate()?;
            if !ids.insert(item.id.as_str()) {
                return Err(StudyError::DuplicateItem {
                    id: item.id.clone(),
                });
            }
        }
        Ok(Study {
            title: f.title,
            assignment: f.assignment,
            texts: f.texts,
            codes: f.participants.codes,
            conditions,
            questionnaire: f.questionnaire,
        })
    }

    /// The condition named `name`.
    pub fn condition(&self, name: &str) -> Option<&Condition> {
        self.conditions.iter().find(|c| c.name() == name)
    }
}

fn condition(c: ConditionFile) -> Result<Condition, StudyError> {
    let name = c.name.clone();
    let grid = load_world(&c.world).map_err(|source| StudyError::World {
        condition: name.clone(),
        source,
    })?;
    // The page draws colour worlds (see `crate::web::WebError::DeclaredWorld`).
    if !grid.features().is_colours() {
        return Err(StudyError::DeclaredWorld { condition: name });
    }
    let mut run = RunOptions::paper(grid);
    run.episodes = c.episodes;
    run.max_steps = c.max_steps;
    run.seed = c.seed;
    for option in &c.teacher {
        match option.as_str() {
            "follow-instructions" => run.follow_instructions = true,
            "request-feedback" => run.request_feedback = true,
            "prepopulate" => run.prepopulate = true,
            _ => {
                return Err(StudyError::UnknownOption {
                    condition: name,
                    option: option.clone(),
                });
            }
        }
    }
    let mut offered = Offered {
        instructions: false,
        scores: false,
    };
    for kind in &c.feedback {
        match kind.as_str() {
            "instruction" => offered.instructions = true,
            "score" => offered.scores = true,
            _ => {
                return Err(StudyError::UnknownFeedback {
                    condition: name,
                    kind: kind.clone(),
                });
            }
        }
    }
    if !offered.instructions && !offered.scores {
        return Err(StudyError::NoFeedback { condition: name });
    }
    run.check().map_err(|source| StudyError::Run {
        condition: name.clone(),
        source,
    })?;
    Ok(Condition {
        file: c,
        offered,
        run,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"
title = "t"
assignment = "arrival"
[[condition]]
name = "a"
episodes = 2
"#;

    #[test]
    fn a_small_study_reads_with_its_defaults() {
        let s = Study::from_toml(SMALL).unwrap();
        let c = &s.conditions[0];
        assert_eq!(c.file.world, "builtin:1");
        assert_eq!(
            c.offered,
            Offered {
                instructions: true,
                scores: true
            }
        );
        assert_eq!(c.run_options(0).seed, 0);
        assert_eq!(c.run_options(3).seed, 3);
        assert_eq!(c.run_options(3).episodes, 2);
    }

    #[test]
    fn each_mistake_is_refused_with_its_sentence() {
        let err = |text: &str| Study::from_toml(text).unwrap_err().to_string();
        assert!(
            err(&SMALL.replace(
                "episodes = 2",
                "episodes = 2
colour = 1"
            ))
            .contains("unknown field `colour`"),
            "{}",
            err(&SMALL.replace(
                "episodes = 2",
                "episodes = 2
colour = 1"
            ))
        );
        assert_eq!(
            err(&format!("{SMALL}teacher = [\"fly\"]\n")),
            "condition \"a\": unknown teacher option \"fly\" (the options are follow-instructions, request-feedback, prepopulate)"
        );
        assert_eq!(
            err(&format!("{SMALL}feedback = []\n")),
            "condition \"a\": feedback offers nothing (list instruction, score or both)"
        );
        assert_eq!(
            err(&format!("{SMALL}[participants]\ncodes = [\"x\", \"x\"]\n")),
            "participant code \"x\" is listed twice: each participant needs a code of their own"
        );
        assert!(
            err(&format!("{SMALL}[participants]\ncodes = [\"a b\"]\n"))
                .starts_with("participant code \"a b\" is not")
        );
        assert_eq!(
            err(&format!(
                "{SMALL}[[condition]]\nname = \"a\"\nepisodes = 1\n"
            )),
            "two conditions are named \"a\": give each condition its own name"
        );
        assert!(err(&SMALL.replace("episodes = 2", "episodes = 0")).contains("condition \"a\""));
        assert_eq!(
            err("title = \"t\"\nassignment = \"arrival\"\n"),
            "the study lists no [[condition]]"
        );
        let item = "[[questionnaire.end]]\nid = \"q\"\ntext = \"?\"\nkind = \"likert\"\n";
        assert_eq!(
            err(&format!("{SMALL}{item}min = 3\nmax = 3\n")),
            "questionnaire item \"q\": a likert scale needs min below max"
        );
        assert!(Study::from_toml(&format!("{SMALL}{item}")).is_ok());
        assert_eq!(
            err(&format!("{SMALL}{item}{}", item.replace("likert", "text"))),
            "two questionnaire items have the id \"q\": give each item its own id"
        );
    }

    #[test]
    fn likert_and_text_answers_are_checked() {
        let likert = Item {
            id: "ease".into(),
            text: "?".into(),
            kind: ItemKind::Likert,
            min: Some(1),
            max: Some(5),
            low: String::new(),
            high: String::new(),
            max_chars: None,
            optional: false,
        };
        assert_eq!(likert.check(&5.into()), Ok(Response::Likert(5)));
        for bad in [serde_json::json!(0), 6.into(), 2.5.into(), "3".into()] {
            let e = likert.check(&bad).unwrap_err();
            assert!(
                e.to_string()
                    .starts_with("ease: an answer is a whole number from 1 to 5"),
                "{e}"
            );
        }
        let text = Item {
            kind: ItemKind::Text,
            min: None,
            max: None,
            max_chars: Some(3),
            id: "why".into(),
            ..likert.clone()
        };
        assert_eq!(text.check(&"abc".into()), Ok(Response::Text("abc".into())));
        assert!(text.check(&"abcd".into()).is_err());
        let mut answers = serde_json::Map::new();
        answers.insert("ease".into(), 2.into());
        assert_eq!(
            check_answers(&[likert.clone(), text.clone()], &answers),
            Err(AnswerError::Missing { id: "why".into() })
        );
        answers.insert("other".into(), 2.into());
        assert_eq!(
            check_answers(&[likert], &answers),
            Err(AnswerError::Unknown { id: "other".into() })
        );
    }
}
