//! A user study on the web pendant: many participants at once, each teaching their own
//! learner under the conditions a study file assigns them, questionnaires after episodes and
//! at the end, an experimenter's page, and everything written as it happens so that a
//! restarted server resumes every participant (docs/study.md).
//!
//! * [`config`]: the study file, read and checked whole.
//! * [`assign`]: which conditions a participant teaches, in which order.
//! * [`log`]: what is written to the output directory, and how it is read back.
//! * [`session`]: one participant's session (their blocks' runs, questionnaires, pause, end).
//! * [`server`]: the HTTP server: start page, participants' sessions, experimenter's page.
//! * [`simulate`]: simulated participants taking part over HTTP, with think times.
//! * [`report`]: the report of a study's output: every log replayed, metrics per
//!   participant and per condition, a CSV and SVG plots.

pub mod assign;
pub mod config;
pub mod log;
pub mod report;
pub mod server;
pub mod session;
pub mod simulate;
