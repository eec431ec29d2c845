//! A person teaching at a browser: what the page may answer, what each answer means, and the
//! teacher that waits for it. The server and the page are [`crate::web`]; the teaching rules
//! are here, so that the web layer only carries answers and shows what the run holds.
//!
//! On every step the [`WebTeacher`] shows a [`Question`] on its [`Board`] and waits for an
//! [`Answer`] naming that question. The page can send:
//!
//! * an instruction of an action (the arrow keys, `w a s d x`, the instruct buttons), or a
//!   click on a cell: a cell next to the robot instructs the move into it, the robot's own
//!   cell instructs Stay, any other cell is refused with the reason;
//! * a score of the announced action, a number in `-2..=2`;
//! * nothing (Enter, "no feedback"): the robot just moves;
//! * "end the episode": no feedback for the rest of this episode. The episode plays out
//!   without the teacher (the robot follows its own announced actions until the goal or the
//!   step limit), and the next episode asks again. Each of those steps is a no-feedback line
//!   of the log, marked `"ended_episode":true`, so that `--teacher human --replay` gives them
//!   the same answer and the replay is the same run;
//! * "quit": the session ends, as the terminal's `q` (a `null` line in the log).
//!
//! Whatever the feedback, the robot then takes the action it announced (docs/model.md,
//! "Acting"): an instruction teaches, it does not steer this step.
//!
//! Answers are logged before they are acknowledged, with the terminal teacher's [`Log`], so
//! that what the page was told was taken is in the log even if the browser is closed at once.
//! Like the terminal teacher, the web teacher draws no random numbers.

use super::human::{HumanError, Log, LogEntry};
use super::{ActionName, Feedback, Reply, Teach, TeachError, View};
use crate::HostGrid;
use rand_xorshift::XorShiftRng;
use serde::{Deserialize, Serialize};
use std::sync::mpsc::{Receiver, Sender};
use tutelage_core::Action;

/// The lowest and highest score the page gives: the terminal's ([`super::human`]).
pub use super::human::SCORE_RANGE;

/// What the page asks the teacher about: the robot at a state, with its announced action.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Question {
    /// This session's question number, from 1: an answer names the question it answers.
    pub id: u64,
    /// Episode, from 0.
    pub episode: usize,
    /// Step within the episode, from 0.
    pub step: usize,
    /// The robot's state.
    pub state: usize,
    /// The action it announced.
    pub announced: ActionName,
}

/// What the person did on the page.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Input {
    /// Instruct an action (a key or an instruct button).
    Instruct {
        /// The action.
        action: ActionName,
    },
    /// A click on a cell of the grid.
    Cell {
        /// The cell (state index).
        cell: usize,
    },
    /// Score the announced action.
    Score {
        /// The score, in [`SCORE_RANGE`].
        value: f32,
    },
    /// No feedback: the robot just moves.
    Nothing,
    /// No feedback for the rest of this episode.
    EndEpisode,
    /// End the session.
    Quit,
}

/// What an accepted [`Input`] means.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Decision {
    /// Feedback on this step.
    Give(Feedback),
    /// No feedback on this step nor on the rest of the episode.
    EndEpisode,
    /// The session ends.
    Quit,
}

/// Why an answer was not taken; the page shows the sentence.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Refused {
    /// A click on a cell that is neither the robot's nor next to it.
    #[error(
        "row {}, column {} is not next to the robot (row {}, column {}): click one of the cells beside it, or the robot itself for Stay",
        cell.0, cell.1, robot.0, robot.1
    )]
    NotNextToRobot {
        /// The clicked cell's (row, column), from 0 (as printed: the terminal's numbering).
        cell: (usize, usize),
        /// The robot's (row, column), from 0.
        robot: (usize, usize),
    },
    /// A cell the world does not have.
    #[error("there is no cell {cell} in this world")]
    NoSuchCell {
        /// The cell.
        cell: usize,
    },
    /// A score outside `-2..=2`, or not a number.
    #[error("a score is a number from -2 to 2, not {value}")]
    Score {
        /// The score.
        value: f32,
    },
    /// The answer names a question that is not the one being asked.
    #[error("the robot has moved on since: look at the page again and answer its new question")]
    Stale,
    /// The robot is not waiting for feedback (it is learning, moving, or between episodes).
    #[error("the robot is not asking right now: wait until it announces its next move")]
    NotAsking,
    /// Another tab holds the session.
    #[error("this page only watches: another tab is teaching (take over to teach from here)")]
    ReadOnly,
    /// The session has ended.
    #[error("the session is over")]
    Over,
    /// A kind of feedback this session does not take (a study's condition offers only some).
    #[error("this session takes no {kind}: {offered}")]
    NotOffered {
        /// The kind refused: "instructions" or "scores".
        kind: &'static str,
        /// What it takes, as a sentence.
        offered: &'static str,
    },
}

/// The kinds of feedback a session takes (both unless a study's condition says otherwise);
/// "no feedback", "end the episode" and "quit" are always taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Offered {
    /// Action instructions (keys, instruct buttons, clicks on cells).
    pub instructions: bool,
    /// Scores of the announced action.
    pub scores: bool,
}

impl Offered {
    /// Both kinds.
    pub const ALL: Offered = Offered {
        instructions: true,
        scores: true,
    };

    /// Why `input` is not taken in a session that offers `self`, if it is not.
    pub fn check(self, input: &Input) -> Result<(), Refused> {
        let offered = match (self.instructions, self.scores) {
            (true, false) => "instruct the robot, or give no feedback",
            (false, true) => "score the robot's move, or give no feedback",
            _ => "give no feedback",
        };
        match input {
            Input::Instruct { .. } | Input::Cell { .. } if !self.instructions => {
                Err(Refused::NotOffered {
                    kind: "instructions",
                    offered,
                })
            }
            Input::Score { .. } if !self.scores => Err(Refused::NotOffered {
                kind: "scores",
                offered,
            }),
            _ => Ok(()),
        }
    }
}

/// The action that moves from `from` to the neighbouring `to`, Stay for `to == from`, or why
/// `to` cannot be instructed by a click.
pub fn clicked_action(grid: &HostGrid, from: usize, to: usize) -> Result<Action, Refused> {
    if to >= grid.len() {
        return Err(Refused::NoSuchCell { cell: to });
    }
    if to == from {
        return Ok(Action::Stay);
    }
    // A move that bumps has no cell to click: only real moves are found.
    Action::ALL
        .into_iter()
        .find(|&a| a != Action::Stay && !grid.bumps(from, a) && grid.next(from, a) == to)
        .ok_or_else(|| Refused::NotNextToRobot {
            cell: grid.position(to),
            robot: grid.position(from),
        })
}

/// What `input` means for the robot at `state`, or why it is refused.
pub fn interpret(grid: &HostGrid, state: usize, input: Input) -> Result<Decision, Refused> {
    Ok(match input {
        Input::Instruct { action } => Decision::Give(Feedback::Instruction { action }),
        Input::Cell { cell } => {
            Decision::Give(Feedback::instruct(clicked_action(grid, state, cell)?))
        }
        Input::Score { value } => {
            let value =
                super::human::check_score(value).map_err(|e| Refused::Score { value: e.value })?;
            Decision::Give(Feedback::score(value))
        }
        Input::Nothing => Decision::Give(Feedback::None),
        Input::EndEpisode => Decision::EndEpisode,
        Input::Quit => Decision::Quit,
    })
}

/// One answer from the page, and where its verdict goes.
#[derive(Debug)]
pub struct Answer {
    /// The [`Question::id`] it answers.
    pub question: u64,
    /// What the person did.
    pub input: Input,
    /// `Ok` once the answer is taken (and logged), or why it was not.
    pub verdict: Sender<Result<(), Refused>>,
}

/// Where the teacher shows its question: the page's server ([`crate::web`]), or a test.
pub trait Board: Send {
    /// The question now asked, or `None` once it is answered.
    fn ask(&self, question: Option<&Question>);
}

/// The teacher behind the web page: shows each question on its board and blocks until an
/// answer to it arrives on its channel.
pub struct WebTeacher {
    board: Box<dyn Board>,
    answers: Receiver<Answer>,
    log: Option<Log>,
    ended: Option<usize>,
    asked: u64,
    offered: Offered,
    timed: bool,
}

impl WebTeacher {
    /// A teacher asking on `board`, answered on `answers`, writing `log` if given.
    pub fn new(board: Box<dyn Board>, answers: Receiver<Answer>, log: Option<Log>) -> Self {
        WebTeacher {
            board,
            answers,
            log,
            ended: None,
            asked: 0,
            offered: Offered::ALL,
            timed: false,
        }
    }

    /// The same teacher taking only the feedback `offered` (anything else is refused with
    /// [`Refused::NotOffered`], and nothing is logged).
    pub fn offering(mut self, offered: Offered) -> Self {
        self.offered = offered;
        self
    }

    /// The same teacher writing, on each line of its log, the milliseconds from showing the
    /// question to taking its answer (`think_ms`).
    pub fn timing(mut self) -> Self {
        self.timed = true;
        self
    }

    /// The teacher had ended episode `episode` (a session resumed from a log that stops in
    /// the middle of an ended episode): its remaining steps are not asked either.
    pub fn ended_before(&mut self, episode: usize) {
        self.ended = Some(episode);
    }

    /// Ends the session on the step of `view` without asking: logs it as a quit (a `null`
    /// line), as the page's "quit" would.
    pub fn end_session(&mut self, view: &View<'_>) -> Result<Reply, TeachError> {
        self.board.ask(None);
        self.log(view, None, false, None)?;
        Ok(Reply::Quit)
    }

    fn log(
        &mut self,
        view: &View<'_>,
        feedback: Option<Feedback>,
        ended_episode: bool,
        think: Option<std::time::Duration>,
    ) -> Result<(), HumanError> {
        let think_ms = think
            .filter(|_| self.timed)
            .map(|d| d.as_millis().min(u128::from(u64::MAX)) as u64);
        match &mut self.log {
            Some(log) => log.entry(&LogEntry {
                episode: view.episode,
                step: view.step,
                state: view.state,
                announced: ActionName(view.announced),
                feedback,
                ended_episode,
                think_ms,
            }),
            None => Ok(()),
        }
    }
}

impl Teach for WebTeacher {
    fn reply(&mut self, view: &View<'_>, _rng: &mut XorShiftRng) -> Result<Reply, TeachError> {
        if self.ended == Some(view.episode) {
            self.log(view, Some(Feedback::None), true, None)?;
            return Ok(Reply::Give(Feedback::None));
        }
        self.ended = None;
        self.asked += 1;
        let question = Question {
            id: self.asked,
            episode: view.episode,
            step: view.step,
            state: view.state,
            announced: ActionName(view.announced),
        };
        self.board.ask(Some(&question));
        let shown = std::time::Instant::now();
        loop {
            let Ok(answer) = self.answers.recv() else {
                // Nobody can answer any more (the server is gone): the session ends here.
                self.board.ask(None);
                self.log(view, None, false, None)?;
                return Ok(Reply::Quit);
            };
            if answer.question != question.id {
                // A verdict nobody waits for any more is nobody's loss.
                let _ = answer.verdict.send(Err(Refused::Stale));
                continue;
            }
            let decision = match self
                .offered
                .check(&answer.input)
                .and_then(|()| interpret(view.grid, view.state, answer.input))
            {
                Ok(d) => d,
                Err(refused) => {
                    let _ = answer.verdict.send(Err(refused));
                    continue;
                }
            };
            let (reply, logged, ended) = match decision {
                Decision::Give(f) => (Reply::Give(f), Some(f), false),
                Decision::EndEpisode => (Reply::Give(Feedback::None), Some(Feedback::None), true),
                Decision::Quit => (Reply::Quit, None, false),
            };
            self.log(view, logged, ended, Some(shown.elapsed()))?;
            if ended {
                self.ended = Some(view.episode);
            }
            // The question is withdrawn before the page hears that its answer was taken, so
            // that a second answer to it is refused rather than taken for the next step.
            self.board.ask(None);
            let _ = answer.verdict.send(Ok(()));
            return Ok(reply);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::{self, RunOptions};
    use crate::teacher::human::Replay;
    use std::sync::mpsc;

    #[test]
    fn clicks_instruct_moves_into_neighbours_and_stay_on_the_robot() {
        let grid = HostGrid::builtin(1).unwrap();
        // (1, 1) is state 11: its neighbours are 1 (up), 12 (right), 21 (down), 10 (left).
        for (cell, a) in [
            (1, Action::Up),
            (12, Action::Right),
            (21, Action::Down),
            (10, Action::Left),
            (11, Action::Stay),
        ] {
            assert_eq!(clicked_action(&grid, 11, cell), Ok(a), "{cell}");
        }
        let e = clicked_action(&grid, 11, 13).unwrap_err();
        assert_eq!(
            e,
            Refused::NotNextToRobot {
                cell: (1, 3),
                robot: (1, 1)
            }
        );
        assert!(
            e.to_string()
                .starts_with("row 1, column 3 is not next to the robot (row 1, column 1)"),
            "{e}"
        );
        // Diagonals are not neighbours; the row wraps at the border, the grid does not.
        assert!(clicked_action(&grid, 11, 22).is_err());
        assert!(clicked_action(&grid, 10, 9).is_err());
        assert_eq!(
            clicked_action(&grid, 0, 50),
            Err(Refused::NoSuchCell { cell: 50 })
        );
    }

    #[test]
    fn scores_are_from_minus_two_to_two() {
        let grid = HostGrid::builtin(1).unwrap();
        for v in [-2.0, -1.0, 0.0, 0.5, 2.0] {
            assert_eq!(
                interpret(&grid, 0, Input::Score { value: v }),
                Ok(Decision::Give(Feedback::score(v)))
            );
        }
        for v in [-2.5, 3.0, f32::NAN, f32::INFINITY] {
            assert!(
                interpret(&grid, 0, Input::Score { value: v }).is_err(),
                "{v}"
            );
        }
        assert_eq!(
            interpret(&grid, 0, Input::Nothing),
            Ok(Decision::Give(Feedback::None))
        );
        assert_eq!(
            interpret(&grid, 0, Input::EndEpisode),
            Ok(Decision::EndEpisode)
        );
        assert_eq!(interpret(&grid, 0, Input::Quit), Ok(Decision::Quit));
    }

    #[test]
    fn only_the_offered_kinds_are_taken() {
        let instruct = Input::Instruct {
            action: ActionName(Action::Up),
        };
        let score = Input::Score { value: 1.0 };
        let only_instructions = Offered {
            instructions: true,
            scores: false,
        };
        assert_eq!(only_instructions.check(&instruct), Ok(()));
        let e = only_instructions.check(&score).unwrap_err();
        assert_eq!(
            e.to_string(),
            "this session takes no scores: instruct the robot, or give no feedback"
        );
        let only_scores = Offered {
            instructions: false,
            scores: true,
        };
        assert!(only_scores.check(&Input::Cell { cell: 3 }).is_err());
        assert!(only_scores.check(&instruct).is_err());
        for always in [Input::Nothing, Input::EndEpisode, Input::Quit] {
            assert_eq!(only_scores.check(&always), Ok(()));
            assert_eq!(only_instructions.check(&always), Ok(()));
        }
        assert_eq!(Offered::ALL.check(&score), Ok(()));
    }

    #[test]
    fn inputs_have_the_documented_json() {
        let back: Input = serde_json::from_str(r#"{"kind":"instruct","action":"left"}"#).unwrap();
        assert_eq!(
            back,
            Input::Instruct {
                action: ActionName(Action::Left)
            }
        );
        for (text, want) in [
            (r#"{"kind":"cell","cell":7}"#, Input::Cell { cell: 7 }),
            (
                r#"{"kind":"score","value":-2}"#,
                Input::Score { value: -2.0 },
            ),
            (r#"{"kind":"nothing"}"#, Input::Nothing),
            (r#"{"kind":"end_episode"}"#, Input::EndEpisode),
            (r#"{"kind":"quit"}"#, Input::Quit),
        ] {
            assert_eq!(serde_json::from_str::<Input>(text).unwrap(), want, "{text}");
        }
        assert!(serde_json::from_str::<Input>(r#"{"kind":"fly"}"#).is_err());
    }

    /// A board that passes on what it is shown.
    struct Shown(Sender<Option<Question>>);

    impl Board for Shown {
        fn ask(&self, question: Option<&Question>) {
            let _ = self.0.send(question.copied());
        }
    }

    /// The questions a person saw and the verdicts on their answers.
    type Seen = (Vec<Question>, Vec<Result<(), Refused>>);

    /// A person who answers each question shown with the next of `script`'s inputs (a refused
    /// input is followed by the next one, to the same question), who first answers the first
    /// question as if it were another; returns the questions and the verdicts.
    fn person(
        shown: Receiver<Option<Question>>,
        answers: Sender<Answer>,
        script: Vec<Input>,
    ) -> std::thread::JoinHandle<Seen> {
        std::thread::spawn(move || {
            let (mut questions, mut verdicts) = (Vec::new(), Vec::new());
            let mut script = script.into_iter();
            let ask = |question, input| {
                let (tx, rx) = mpsc::channel();
                answers
                    .send(Answer {
                        question,
                        input,
                        verdict: tx,
                    })
                    .unwrap();
                rx.recv().unwrap()
            };
            // Until the teacher is gone.
            while let Ok(shown) = shown.recv() {
                let Some(q) = shown else { continue };
                questions.push(q);
                if q.id == 1 {
                    verdicts.push(ask(99, Input::Nothing));
                }
                for input in script.by_ref() {
                    let v = ask(q.id, input);
                    verdicts.push(v.clone());
                    if v.is_ok() {
                        break;
                    }
                }
            }
            (questions, verdicts)
        })
    }

    #[test]
    fn a_web_session_replays_exactly_from_its_log() {
        let dir = std::env::temp_dir().join(format!("tutelage-web-unit-{}", std::process::id()));
        let path = dir.with_extension("jsonl");
        let mut opts = RunOptions::paper(HostGrid::builtin(1).unwrap());
        opts.episodes = 3;
        opts.max_steps = 6;
        opts.seed = 5;
        let log = Log::create(&path, &opts.header()).unwrap();
        let (show, shown) = mpsc::channel();
        let (tx, rx) = mpsc::channel();
        let mut teacher = WebTeacher::new(Box::new(Shown(show)), rx, Some(log));
        let up = ActionName(Action::Up);
        let script = vec![
            Input::Cell { cell: 0 }, // refused (far from every start but one) or taken
            Input::Instruct { action: up },
            Input::Score { value: 2.0 },
            Input::Nothing,
            Input::EndEpisode,
            Input::Score { value: -1.0 },
            Input::Instruct {
                action: ActionName(Action::Stay),
            },
            Input::EndEpisode,
            Input::Score { value: 1.0 },
            Input::Quit,
        ];
        let person = person(shown, tx, script);
        let live = run::run(&opts, &mut teacher, |_| {}).unwrap();
        drop(teacher);
        let (questions, verdicts) = person.join().unwrap();
        // The stale answer to the first question is refused as stale.
        assert_eq!(verdicts[0], Err(Refused::Stale));
        assert!(live.quit);
        assert!(live.episodes.len() >= 2, "{live:?}");
        // An ended episode is not asked again: its steps after the end are logged as ended,
        // and the episode ran to its goal or its step limit.
        let text = std::fs::read_to_string(&path).unwrap();
        let entries: Vec<LogEntry> = text
            .lines()
            .skip(1)
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let first_end = entries.iter().position(|e| e.ended_episode).unwrap();
        let ended_in = entries[first_end].episode;
        assert!(
            entries[first_end..]
                .iter()
                .take_while(|e| e.episode == ended_in)
                .all(|e| e.ended_episode && e.feedback == Some(Feedback::None))
        );
        let rec = &live.episodes[ended_in];
        let steps_logged = entries.iter().filter(|e| e.episode == ended_in).count();
        assert_eq!(steps_logged, rec.steps);
        assert!(rec.reached_goal || rec.steps == opts.max_steps);
        assert_eq!(entries.last().unwrap().feedback, None, "the quit");
        // Questions count up from 1; the ended steps asked none.
        let ids: Vec<u64> = questions.iter().map(|q| q.id).collect();
        assert_eq!(ids, (1..=ids.len() as u64).collect::<Vec<_>>());
        let automatic = entries
            .windows(2)
            .filter(|w| w[0].ended_episode && w[1].ended_episode && w[0].episode == w[1].episode)
            .count();
        assert!(automatic > 0);
        assert_eq!(questions.len(), entries.len() - automatic);

        let mut replay = Replay::open(&path, &opts.header()).unwrap();
        let again = run::run(&opts, &mut replay, |_| {}).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(again, live);
    }
}
