//! A user study on the web pendant: many participants at once, each teaching their own
//! learner under the conditions a study file assigns them, questionnaires after episodes and
//! at the end (docs/study.md).
//!
//! * [`config`]: the study file, read and checked whole.
//! * [`assign`]: which conditions a participant teaches, in which order.

pub mod assign;
pub mod config;
