//! The report of a study's output directory: every block's log replayed, and the metrics per
//! participant and per condition, as CSV files, SVG plots and a text summary.
//!
//! Each block's teaching log is replayed as `train --teacher human --replay` replays it, with
//! the run the study gave that participant; the replay's episode records must equal the
//! records the live run wrote to the participant's responses (`learnt` lines) bit for bit.
//! A log that does not (or does not replay at all) is named in [`Report::mismatches`], and
//! its numbers stay out of the condition summaries.
//!
//! Files written (into the folder given to [`Report::write`]):
//!
//! * `episodes.csv`: one row per participant, block and episode: the replay's goal success,
//!   violations, steps, the feedback given (instructions, scores, no feedback), the median
//!   think time of the episode's answers, and that episode's questionnaire answers (one
//!   column per item).
//! * `blocks.csv`: one row per participant and block: episodes, final goal success and
//!   violations, feedback totals, median think time, whether the replay reproduced the run.
//! * `participants.csv`: one row per participant: conditions in order and the end
//!   questionnaire's answers.
//! * `conditions.csv`: one row per condition: participants, median final goal success and
//!   violations, median feedback per participant, median think time, and the median of each
//!   Likert item's answers.
//! * `goal-violations.svg`, `effort.svg`: per condition, the mean over its participants per
//!   episode (band: +-0.25 standard deviations).
//! * `report.md`: the conditions' table and the mismatches.

use super::config::{ItemKind, Response, Study, StudyError};
use super::log::{self, LogError, ResponseLine};
use crate::experiment::plot::{self, PlotError};
use crate::experiment::summary::{Band, CurveSummary};
use crate::run::{self, RunOptions};
use crate::teacher::Feedback;
use crate::teacher::human::{LogEntry, Replay};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why the report cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The output directory cannot be read.
    #[error(transparent)]
    Log(#[from] LogError),
    /// Its study file is not a study (it was when it was served: it has been edited).
    #[error("{}: {source}", path.display())]
    Study {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: Box<StudyError>,
    },
    /// A report file cannot be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A CSV file cannot be written.
    #[error("cannot write {}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: csv::Error,
    },
    /// A plot cannot be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// One episode of one participant's block, as replayed.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRow {
    /// The participant's code.
    pub code: String,
    /// The condition.
    pub condition: String,
    /// The block, from 1.
    pub block: usize,
    /// The episode, from 1.
    pub episode: usize,
    /// Steps taken.
    pub steps: usize,
    /// Deterministic goal success after the episode.
    pub goal_success: f32,
    /// Deterministic violations after the episode.
    pub violations: f32,
    /// Action instructions given.
    pub instructions: usize,
    /// Scores given (zero scores included).
    pub scores: usize,
    /// Steps answered with no feedback (an ended episode's steps included).
    pub nothing: usize,
    /// Median think time of the episode's timed answers, in milliseconds.
    pub median_think_ms: Option<u64>,
    /// The episode's questionnaire answers.
    pub answers: Vec<(String, Response)>,
}

/// One participant's block.
#[derive(Clone, Debug, PartialEq)]
pub struct BlockRow {
    /// The participant's code.
    pub code: String,
    /// Order of arrival, from 0.
    pub number: usize,
    /// The condition.
    pub condition: String,
    /// The block, from 1.
    pub block: usize,
    /// Episodes completed.
    pub episodes: usize,
    /// The last episode's goal success (NaN without one).
    pub goal_success: f32,
    /// The last episode's violations (NaN without one).
    pub violations: f32,
    /// Instructions in the block (an unfinished episode's included).
    pub instructions: usize,
    /// Scores in the block (an unfinished episode's included).
    pub scores: usize,
    /// No-feedback answers in the block (an unfinished episode's included).
    pub nothing: usize,
    /// Median think time of the block's timed answers, in milliseconds.
    pub median_think_ms: Option<u64>,
    /// Whether the replay reproduced the live run's records.
    pub reproduced: bool,
}

/// One participant.
#[derive(Clone, Debug, PartialEq)]
pub struct ParticipantRow {
    /// The code.
    pub code: String,
    /// Order of arrival, from 0.
    pub number: usize,
    /// The conditions of the blocks, in order.
    pub blocks: Vec<String>,
    /// The end questionnaire's answers.
    pub end: Vec<(String, Response)>,
}

/// One condition over its (reproduced) blocks.
#[derive(Clone, Debug, PartialEq)]
pub struct ConditionRow {
    /// The name.
    pub condition: String,
    /// Blocks taught in it (one per participant given it).
    pub blocks: usize,
    /// Median final goal success.
    pub goal_success: Option<f64>,
    /// Median final violations.
    pub violations: Option<f64>,
    /// Median instructions per block.
    pub instructions: Option<f64>,
    /// Median scores per block.
    pub scores: Option<f64>,
    /// Median no-feedback answers per block.
    pub nothing: Option<f64>,
    /// Median think time over all its timed answers, in milliseconds.
    pub median_think_ms: Option<u64>,
    /// Per Likert item of the episode questionnaire: the median answer.
    pub likert: Vec<(String, Option<f64>)>,
    /// Per episode, over its blocks: goal success, violations, feedback given (instructions
    /// and scores).
    pub curves: [Band; 3],
}

/// The report of a study's output.
#[derive(Clone, Debug)]
pub struct Report {
    title: String,
    /// Every episode.
    pub episodes: Vec<EpisodeRow>,
    /// Every block.
    pub blocks: Vec<BlockRow>,
    /// Every participant.
    pub participants: Vec<ParticipantRow>,
    /// Every condition.
    pub conditions: Vec<ConditionRow>,
    episode_items: Vec<String>,
    end_items: Vec<String>,
    mismatches: Vec<String>,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| !x.is_nan());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

fn median_ms(mut v: Vec<u64>) -> Option<u64> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    Some(v[v.len() / 2])
}

/// Mean and population standard deviation per episode of `rows` (each a curve; shorter
/// curves count only where they reach).
fn band(rows: &[Vec<f64>]) -> Band {
    let len = rows.iter().map(Vec::len).max().unwrap_or(0);
    let (mut mean, mut std) = (Vec::new(), Vec::new());
    for e in 0..len {
        let xs: Vec<f64> = rows.iter().filter_map(|r| r.get(e).copied()).collect();
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / xs.len() as f64;
        mean.push(m);
        std.push(var.sqrt());
    }
    Band { mean, std }
}

/// The entries of a block's log (its header skipped): none if it cannot be read.
fn entries(path: &Path) -> Vec<LogEntry> {
    std::fs::read_to_string(path)
        .map(|t| {
            t.lines()
                .skip(1)
                .filter_map(|l| serde_json::from_str(l).ok())
                .collect()
        })
        .unwrap_or_default()
}

/// Replays the log at `path` with `opts` and compares its records with `logged`; the
/// records, or why they are not the live run's.
fn replay(
    path: &Path,
    opts: &RunOptions,
    logged: &[String],
) -> (Vec<run::EpisodeRecord>, Result<(), String>) {
    let mut teacher = match Replay::open(path, &opts.header()) {
        Ok(t) => t,
        Err(e) => return (Vec::new(), Err(e.to_string())),
    };
    let outcome = match run::run(opts, &mut teacher, |_| {}) {
        Ok(o) => o,
        Err(e) => return (Vec::new(), Err(format!("the replay stopped: {e}"))),
    };
    let records = outcome.episodes;
    if records.len() != logged.len() {
        let n = records.len();
        return (
            records,
            Err(format!(
                "the replay completes {n} episodes, the live run recorded {}",
                logged.len()
            )),
        );
    }
    let differs = records
        .iter()
        .zip(logged)
        .find(|(r, l)| serde_json::to_string(r).ok().as_ref() != Some(*l))
        .map(|(r, l)| {
            let live: serde_json::Value = serde_json::from_str(l).unwrap_or_default();
            format!(
                "episode {} differs: the replay has goal success {} and violations {}, the live run had {} and {} (its record: {l})",
                r.episode, r.goal_success, r.violations, live["goal_success"], live["violations"]
            )
        });
    match differs {
        Some(why) => (records, Err(why)),
        None => (records, Ok(())),
    }
}

impl Report {
    /// Replays and summarises the study output in `dir`.
    pub fn of(dir: &Path) -> Result<Report, ReportError> {
        let study_file = dir.join("study.toml");
        let study = Study::load(&study_file).map_err(|source| ReportError::Study {
            path: study_file.clone(),
            source: Box::new(source),
        })?;
        let episode_items: Vec<String> = study
            .questionnaire
            .episode
            .iter()
            .map(|i| i.id.clone())
            .collect();
        let end_items: Vec<String> = study
            .questionnaire
            .end
            .iter()
            .map(|i| i.id.clone())
            .collect();
        let mut report = Report {
            title: study.title.clone(),
            episodes: Vec::new(),
            blocks: Vec::new(),
            participants: Vec::new(),
            conditions: Vec::new(),
            episode_items,
            end_items,
            mismatches: Vec::new(),
        };
        for p in log::participants(dir)? {
            let pdir = log::participant_dir(dir, &p.code);
            let responses = log::read_responses(&log::responses_file(&pdir))?;
            let mut end = Vec::new();
            let mut learnt: BTreeMap<usize, Vec<String>> = BTreeMap::new();
            let mut asked: BTreeMap<(usize, usize), Vec<(String, Response)>> = BTreeMap::new();
            for line in responses {
                match line {
                    ResponseLine::Learnt { block, record, .. } => {
                        learnt.entry(block).or_default().push(record);
                    }
                    ResponseLine::Episode {
                        block,
                        episode,
                        answers,
                        ..
                    } => {
                        asked.insert((block, episode), answers);
                    }
                    ResponseLine::End { answers, .. } => end = answers,
                    _ => {}
                }
            }
            for (b, name) in p.blocks.iter().enumerate() {
                let path = log::block_log(&pdir, b);
                let Some(condition) = study.condition(name) else {
                    report.mismatches.push(format!(
                        "participant {}, block {}: condition {name:?} is not in the study",
                        p.code,
                        b + 1
                    ));
                    continue;
                };
                if !path.exists() {
                    continue;
                }
                let opts = condition.run_options(p.number);
                let logged = learnt.remove(&b).unwrap_or_default();
                let (records, reproduced) = replay(&path, &opts, &logged);
                if let Err(why) = &reproduced {
                    report.mismatches.push(format!(
                        "participant {}, block {} ({}): {why}",
                        p.code,
                        b + 1,
                        path.display()
                    ));
                }
                let logged_steps = entries(&path);
                let mut block = BlockRow {
                    code: p.code.clone(),
                    number: p.number,
                    condition: name.clone(),
                    block: b + 1,
                    episodes: records.len(),
                    goal_success: records.last().map_or(f32::NAN, |r| r.goal_success),
                    violations: records.last().map_or(f32::NAN, |r| r.violations),
                    instructions: 0,
                    scores: 0,
                    nothing: 0,
                    median_think_ms: median_ms(
                        logged_steps.iter().filter_map(|e| e.think_ms).collect(),
                    ),
                    reproduced: reproduced.is_ok(),
                };
                for r in &records {
                    let of: Vec<&LogEntry> = logged_steps
                        .iter()
                        .filter(|e| e.episode + 1 == r.episode)
                        .collect();
                    let count = |f: fn(&Feedback) -> bool| {
                        of.iter()
                            .filter(|e| e.feedback.as_ref().is_some_and(f))
                            .count()
                    };
                    let row = EpisodeRow {
                        code: p.code.clone(),
                        condition: name.clone(),
                        block: b + 1,
                        episode: r.episode,
                        steps: r.steps,
                        goal_success: r.goal_success,
                        violations: r.violations,
                        instructions: count(|f| matches!(f, Feedback::Instruction { .. })),
                        scores: count(|f| matches!(f, Feedback::Score { .. })),
                        nothing: count(|f| matches!(f, Feedback::None)),
                        median_think_ms: median_ms(of.iter().filter_map(|e| e.think_ms).collect()),
                        answers: asked.remove(&(b, r.episode - 1)).unwrap_or_default(),
                    };
                    report.episodes.push(row);
                }
                // The block's feedback: every logged step, an unfinished episode's too.
                let given = |f: fn(&Feedback) -> bool| {
                    logged_steps
                        .iter()
                        .filter(|e| e.feedback.as_ref().is_some_and(f))
                        .count()
                };
                block.instructions = given(|f| matches!(f, Feedback::Instruction { .. }));
                block.scores = given(|f| matches!(f, Feedback::Score { .. }));
                block.nothing = given(|f| matches!(f, Feedback::None));
                report.blocks.push(block);
            }
            report.participants.push(ParticipantRow {
                code: p.code.clone(),
                number: p.number,
                blocks: p.blocks.clone(),
                end,
            });
        }
        for c in &study.conditions {
            report
                .conditions
                .push(report.condition(c.name(), &study, dir));
        }
        Ok(report)
    }

    fn condition(&self, name: &str, study: &Study, dir: &Path) -> ConditionRow {
        let blocks: Vec<&BlockRow> = self
            .blocks
            .iter()
            .filter(|b| b.condition == name && b.reproduced)
            .collect();
        let of = |b: &BlockRow| -> Vec<&EpisodeRow> {
            self.episodes
                .iter()
                .filter(|e| e.code == b.code && e.block == b.block)
                .collect()
        };
        let curve = |f: &dyn Fn(&EpisodeRow) -> f64| -> Band {
            let rows: Vec<Vec<f64>> = blocks
                .iter()
                .map(|b| of(b).into_iter().map(f).collect())
                .collect();
            band(&rows)
        };
        let per = |f: fn(&BlockRow) -> f64| median(blocks.iter().map(|b| f(b)).collect());
        let thinks: Vec<u64> = blocks
            .iter()
            .flat_map(|b| {
                entries(&log::block_log(
                    &log::participant_dir(dir, &b.code),
                    b.block - 1,
                ))
            })
            .filter_map(|e| e.think_ms)
            .collect();
        let likert = study
            .questionnaire
            .episode
            .iter()
            .filter(|i| i.kind == ItemKind::Likert)
            .map(|i| {
                let values: Vec<f64> = blocks
                    .iter()
                    .flat_map(|b| of(b))
                    .flat_map(|e| e.answers.iter())
                    .filter(|(id, _)| id == &i.id)
                    .filter_map(|(_, r)| match r {
                        Response::Likert(v) => Some(*v as f64),
                        Response::Text(_) => None,
                    })
                    .collect();
                (i.id.clone(), median(values))
            })
            .collect();
        ConditionRow {
            condition: name.to_string(),
            blocks: blocks.len(),
            goal_success: per(|b| f64::from(b.goal_success)),
            violations: per(|b| f64::from(b.violations)),
            instructions: per(|b| b.instructions as f64),
            scores: per(|b| b.scores as f64),
            nothing: per(|b| b.nothing as f64),
            median_think_ms: median_ms(thinks),
            likert,
            curves: [
                curve(&|e| f64::from(e.goal_success)),
                curve(&|e| f64::from(e.violations)),
                curve(&|e| (e.instructions + e.scores) as f64),
            ],
        }
    }

    /// The logs that did not reproduce their learning curve, each with the reason.
    pub fn mismatches(&self) -> &[String] {
        &self.mismatches
    }

    /// The summary as text (Markdown): the conditions' table, then the mismatches.
    pub fn text(&self) -> String {
        let mut t = String::new();
        let _ = writeln!(t, "# {}\n", self.title);
        let _ = writeln!(
            t,
            "{} participants, {} blocks, {} episodes.\n",
            self.participants.len(),
            self.blocks.len(),
            self.episodes.len()
        );
        let likert: Vec<&String> = self
            .conditions
            .first()
            .map(|c| c.likert.iter().map(|(id, _)| id).collect())
            .unwrap_or_default();
        let _ = write!(
            t,
            "| condition | blocks | goal success | violations | instructions | scores | no feedback | think ms |"
        );
        for id in &likert {
            let _ = write!(t, " {id} |");
        }
        let _ = writeln!(t);
        let _ = writeln!(t, "|---{}", "|---".repeat(7 + likert.len()) + "|");
        let f = |x: Option<f64>, digits: usize| {
            x.map_or("–".to_string(), |v| format!("{v:.digits$}"))
        };
        for c in &self.conditions {
            let _ = write!(
                t,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                c.condition,
                c.blocks,
                f(c.goal_success, 3),
                f(c.violations, 3),
                f(c.instructions, 1),
                f(c.scores, 1),
                f(c.nothing, 1),
                c.median_think_ms.map_or("–".into(), |v| v.to_string())
            );
            for (_, v) in &c.likert {
                let _ = write!(t, " {} |", f(*v, 1));
            }
            let _ = writeln!(t);
        }
        let _ = writeln!(
            t,
            "\nMedians over each condition's blocks: goal success and violations after the last episode; feedback per block; think time over all answers.\n"
        );
        if self.mismatches.is_empty() {
            let _ = writeln!(
                t,
                "Every log replays to its learning curve bit for bit ({} blocks).",
                self.blocks.len()
            );
        } else {
            let _ = writeln!(t, "Logs that do not reproduce their learning curve:\n");
            for m in &self.mismatches {
                let _ = writeln!(t, "* {m}");
            }
        }
        t
    }

    /// Writes the CSV files, the plots and `report.md` into `out`; the files written.
    pub fn write(&self, out: &Path) -> Result<Vec<PathBuf>, ReportError> {
        std::fs::create_dir_all(out).map_err(|source| ReportError::Write {
            path: out.to_path_buf(),
            source,
        })?;
        let mut files = Vec::new();
        let ms = |v: Option<u64>| v.map_or(String::new(), |v| v.to_string());
        let answer = |answers: &[(String, Response)], id: &str| {
            answers
                .iter()
                .find(|(i, _)| i == id)
                .map_or(String::new(), |(_, r)| match r {
                    Response::Likert(v) => v.to_string(),
                    Response::Text(t) => t.clone(),
                })
        };
        // Medians to 6 decimals (a median of two f32 values is no f32): trailing zeros off.
        let opt = |x: Option<f64>| {
            x.map_or(String::new(), |v| {
                let t = format!("{v:.6}");
                t.trim_end_matches('0').trim_end_matches('.').to_string()
            })
        };

        let mut rows = vec![
            [
                "participant",
                "condition",
                "block",
                "episode",
                "steps",
                "goal_success",
                "violations",
                "instructions",
                "scores",
                "no_feedback",
                "median_think_ms",
            ]
            .iter()
            .map(|s| s.to_string())
            .chain(self.episode_items.iter().cloned())
            .collect::<Vec<_>>(),
        ];
        for e in &self.episodes {
            let mut r = vec![
                e.code.clone(),
                e.condition.clone(),
                e.block.to_string(),
                e.episode.to_string(),
                e.steps.to_string(),
                e.goal_success.to_string(),
                e.violations.to_string(),
                e.instructions.to_string(),
                e.scores.to_string(),
                e.nothing.to_string(),
                ms(e.median_think_ms),
            ];
            r.extend(self.episode_items.iter().map(|id| answer(&e.answers, id)));
            rows.push(r);
        }
        files.push(csv_file(&out.join("episodes.csv"), &rows)?);

        let mut rows = vec![
            [
                "participant",
                "number",
                "condition",
                "block",
                "episodes",
                "goal_success",
                "violations",
                "instructions",
                "scores",
                "no_feedback",
                "median_think_ms",
                "reproduced",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>(),
        ];
        for b in &self.blocks {
            rows.push(vec![
                b.code.clone(),
                b.number.to_string(),
                b.condition.clone(),
                b.block.to_string(),
                b.episodes.to_string(),
                b.goal_success.to_string(),
                b.violations.to_string(),
                b.instructions.to_string(),
                b.scores.to_string(),
                b.nothing.to_string(),
                ms(b.median_think_ms),
                b.reproduced.to_string(),
            ]);
        }
        files.push(csv_file(&out.join("blocks.csv"), &rows)?);

        let mut rows = vec![
            ["participant", "number", "conditions"]
                .iter()
                .map(|s| s.to_string())
                .chain(self.end_items.iter().cloned())
                .collect::<Vec<_>>(),
        ];
        for p in &self.participants {
            let mut r = vec![p.code.clone(), p.number.to_string(), p.blocks.join(" ")];
            r.extend(self.end_items.iter().map(|id| answer(&p.end, id)));
            rows.push(r);
        }
        files.push(csv_file(&out.join("participants.csv"), &rows)?);

        let likert: Vec<String> = self
            .conditions
            .first()
            .map(|c| {
                c.likert
                    .iter()
                    .map(|(id, _)| format!("median_{id}"))
                    .collect()
            })
            .unwrap_or_default();
        let mut rows = vec![
            [
                "condition",
                "blocks",
                "median_goal_success",
                "median_violations",
                "median_instructions",
                "median_scores",
                "median_no_feedback",
                "median_think_ms",
            ]
            .iter()
            .map(|s| s.to_string())
            .chain(likert)
            .collect::<Vec<_>>(),
        ];
        for c in &self.conditions {
            let mut r = vec![
                c.condition.clone(),
                c.blocks.to_string(),
                opt(c.goal_success),
                opt(c.violations),
                opt(c.instructions),
                opt(c.scores),
                opt(c.nothing),
                ms(c.median_think_ms),
            ];
            r.extend(c.likert.iter().map(|(_, v)| opt(*v)));
            rows.push(r);
        }
        files.push(csv_file(&out.join("conditions.csv"), &rows)?);

        let curves: Vec<CurveSummary> = self
            .conditions
            .iter()
            .map(|c| CurveSummary {
                panel: "study".into(),
                label: c.condition.clone(),
                teacher: "person".into(),
                gamma: 0.9,
                seeds: c.blocks as u64,
                episodes: c.curves[0].mean.len(),
                goal_success: c.curves[0].clone(),
                violations: c.curves[1].clone(),
            })
            .collect();
        let refs: Vec<&CurveSummary> = curves.iter().collect();
        let file = out.join("goal-success.svg");
        plot::plot_chart(
            &file,
            "Goal success per episode",
            "goal success",
            1.0,
            &refs,
            &|c| c.goal_success.clone(),
        )?;
        files.push(file);
        let file = out.join("violations.svg");
        plot::plot_chart(
            &file,
            "Violations per episode",
            "violations",
            0.5,
            &refs,
            &|c| c.violations.clone(),
        )?;
        files.push(file);
        let effort: Vec<CurveSummary> = self
            .conditions
            .iter()
            .zip(&curves)
            .map(|(c, s)| CurveSummary {
                goal_success: c.curves[2].clone(),
                ..s.clone()
            })
            .collect();
        let refs: Vec<&CurveSummary> = effort.iter().collect();
        let file = out.join("effort.svg");
        plot::plot_chart(
            &file,
            "Teacher effort per episode (instructions and scores)",
            "feedback given",
            1.0,
            &refs,
            &|c| c.goal_success.clone(),
        )?;
        files.push(file);

        let file = out.join("report.md");
        std::fs::write(&file, self.text()).map_err(|source| ReportError::Write {
            path: file.clone(),
            source,
        })?;
        files.push(file);
        Ok(files)
    }
}

fn csv_file(path: &Path, rows: &[Vec<String>]) -> Result<PathBuf, ReportError> {
    let err = |source| ReportError::Csv {
        path: path.to_path_buf(),
        source,
    };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    for r in rows {
        w.write_record(r).map_err(err)?;
    }
    w.flush().map_err(|source| ReportError::Write {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(path.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians_and_bands() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(vec![f64::NAN]), None);
        assert_eq!(median_ms(vec![5, 1, 9]), Some(5));
        let b = band(&[vec![0.0, 1.0], vec![1.0]]);
        assert_eq!(b.mean, [0.5, 1.0]);
        assert_eq!(b.std, [0.5, 0.0]);
    }
}
