//! One participant's session: where they are in the study, their blocks' runs (each with its
//! own learner, web teacher and pendant [`Hub`]), their questionnaires, and the experimenter's
//! pause and end.
//!
//! A participant's blocks run on a thread of their own ([`Participant::run`]). A block's run
//! is resumed from its log when there is one: the log's steps are replayed (the run is
//! seeded, so the learner reaches the very state it had), then the person answers on. After
//! each episode the run waits (in its observer) until the episode's questionnaire is
//! answered; after the last block, the end questionnaire. Every answer is written to the
//! participant's files before the page hears that it was taken ([`super::log`]).

use super::config::{AnswerError, Study, check_answers};
use super::log::{
    LogError, ParticipantRecord, ResponseLine, Responses, block_log, now_ms, read_responses,
    repair, responses_file,
};
use crate::run::{self, EpisodeRecord, LocalAgent, Observe, RunError, RunOptions};
use crate::teacher::human::{HumanError, Log, Replay};
use crate::teacher::web::{Answer, Board, Input, Question, WebTeacher};
use crate::teacher::{Reply, Teach, TeachError, View};
use crate::web::hub::{Hub, HubBoard, Screen};
use rand_xorshift::XorShiftRng;
use serde::Serialize;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::mpsc::{self, Sender};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::time::Instant;

/// Where a participant is in the study.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(tag = "stage", rename_all = "snake_case")]
pub enum Stage {
    /// The welcome, consent and instructions page: nothing taught yet.
    Consent,
    /// Teaching block `block` (from 0), in episode `episode` (from 0).
    Teaching {
        /// The block.
        block: usize,
        /// The episode.
        episode: usize,
    },
    /// The questionnaire after episode `episode` of block `block`.
    Episode {
        /// The block.
        block: usize,
        /// The episode.
        episode: usize,
    },
    /// The end questionnaire.
    End,
    /// Everything is done (or the experimenter ended the session).
    Done,
}

/// Why a participant's step is refused or their session stopped.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// A questionnaire answer that is not one.
    #[error(transparent)]
    Answer(#[from] AnswerError),
    /// A questionnaire sent when the participant is not at it.
    #[error("this questionnaire is not being asked now (the page is out of date: load it again)")]
    NotAsked,
    /// The experimenter paused the session.
    #[error("the experimenter has paused this session: wait until it goes on")]
    Paused,
    /// The experimenter ended the session.
    #[error("the session is over")]
    Over,
    /// The participant's files cannot be written or read.
    #[error(transparent)]
    Log(#[from] LogError),
    /// A block's log cannot be opened or replayed.
    #[error(transparent)]
    Human(#[from] HumanError),
    /// A block's run failed.
    #[error("block {block}: {source}")]
    Run {
        /// The block, from 1.
        block: usize,
        /// Why.
        #[source]
        source: RunError,
    },
}

/// What the experimenter sees of a participant, and the participant of themselves.
#[derive(Clone, Debug, Serialize)]
pub struct Status {
    /// The code.
    pub code: String,
    /// Order of arrival, from 0.
    pub number: usize,
    /// The conditions of the blocks.
    pub blocks: Vec<String>,
    /// Where they are.
    pub stage: Stage,
    /// Paused by the experimenter.
    pub paused: bool,
    /// Ended by the experimenter.
    pub ended: bool,
    /// Answers taken on the teaching pages (all blocks, this server's life: a resumed one
    /// counts the replayed ones too).
    pub answers: usize,
    /// Milliseconds of the last answer's think time (from the question shown to the answer
    /// taken), if any was taken live.
    pub last_think_ms: Option<u64>,
    /// The median think time of the answers taken live, in milliseconds.
    pub median_think_ms: Option<u64>,
    /// Questionnaires answered (after episodes, and at the end).
    pub questionnaires: usize,
    /// The latest questionnaire answers, as `id: value` text.
    pub last_answers: Vec<(String, String)>,
    /// The error that stopped the session, if one did.
    pub error: Option<String>,
}

struct State {
    stage: Stage,
    consented: bool,
    answered: BTreeSet<(usize, usize)>,
    learnt: BTreeSet<(usize, usize)>,
    end_answered: bool,
    done_blocks: BTreeSet<usize>,
    paused: bool,
    ended: bool,
    shown: Instant,
    answers: usize,
    thinks: Vec<u64>,
    questionnaires: usize,
    last_answers: Vec<(String, String)>,
    error: Option<String>,
    responses: Responses,
    hub: Option<Arc<Hub>>,
    answers_tx: Option<Sender<Answer>>,
}

/// One participant: their record, where they are, and their current block's pendant.
pub struct Participant {
    /// The fixed facts.
    pub record: ParticipantRecord,
    study: Arc<Study>,
    dir: PathBuf,
    state: Mutex<State>,
    changed: Condvar,
}

impl Participant {
    /// The participant of `record`, whose files are in `dir`, resumed from what those files
    /// hold (nothing for a new one).
    pub fn open(
        study: Arc<Study>,
        record: ParticipantRecord,
        dir: PathBuf,
    ) -> Result<Participant, LogError> {
        let path = responses_file(&dir);
        let lines = read_responses(&path)?;
        let responses = Responses::open(&path)?;
        let mut st = State {
            stage: Stage::Consent,
            consented: false,
            answered: BTreeSet::new(),
            learnt: BTreeSet::new(),
            end_answered: false,
            done_blocks: BTreeSet::new(),
            paused: false,
            ended: false,
            shown: Instant::now(),
            answers: 0,
            thinks: Vec::new(),
            questionnaires: 0,
            last_answers: Vec::new(),
            error: None,
            responses,
            hub: None,
            answers_tx: None,
        };
        for line in lines {
            match line {
                ResponseLine::Consent { .. } => st.consented = true,
                ResponseLine::Episode {
                    block,
                    episode,
                    answers,
                    ..
                } => {
                    st.answered.insert((block, episode));
                    st.questionnaires += 1;
                    st.last_answers = shown(&answers);
                }
                ResponseLine::End { answers, .. } => {
                    st.end_answered = true;
                    st.questionnaires += 1;
                    st.last_answers = shown(&answers);
                }
                ResponseLine::Learnt { block, episode, .. } => {
                    st.learnt.insert((block, episode));
                }
                ResponseLine::BlockDone { block, .. } => {
                    st.done_blocks.insert(block);
                }
                ResponseLine::Paused { paused, .. } => st.paused = paused,
                ResponseLine::Ended { .. } => st.ended = true,
            }
        }
        Ok(Participant {
            record,
            study,
            dir,
            state: Mutex::new(st),
            changed: Condvar::new(),
        })
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The current block's pendant, while a block is being taught.
    pub fn hub(&self) -> Option<Arc<Hub>> {
        self.lock().hub.clone()
    }

    /// Where the participant is.
    pub fn stage(&self) -> Stage {
        self.lock().stage
    }

    /// Whether the experimenter paused the session.
    pub fn paused(&self) -> bool {
        self.lock().paused
    }

    /// What the experimenter sees.
    pub fn status(&self) -> Status {
        let st = self.lock();
        let mut sorted = st.thinks.clone();
        sorted.sort_unstable();
        Status {
            code: self.record.code.clone(),
            number: self.record.number,
            blocks: self.record.blocks.clone(),
            stage: st.stage,
            paused: st.paused,
            ended: st.ended,
            answers: st.answers,
            last_think_ms: st.thinks.last().copied(),
            median_think_ms: (!sorted.is_empty()).then(|| sorted[sorted.len() / 2]),
            questionnaires: st.questionnaires,
            last_answers: st.last_answers.clone(),
            error: st.error.clone(),
        }
    }

    fn set_stage(&self, st: &mut State, stage: Stage) {
        st.stage = stage;
        st.shown = Instant::now();
        self.changed.notify_all();
    }

    /// The participant agrees to the consent text: written, then the blocks may start.
    pub fn consent(&self) -> Result<(), SessionError> {
        let mut st = self.lock();
        if st.ended {
            return Err(SessionError::Over);
        }
        if st.consented {
            return Ok(());
        }
        st.responses
            .write(&ResponseLine::Consent { at_ms: now_ms() })?;
        st.consented = true;
        self.changed.notify_all();
        Ok(())
    }

    /// The participant's answers to the questionnaire now asked (`block`, `episode` name the
    /// episode's one; `None` the end one). Checked, written, then taken; refused whole
    /// (nothing written) if any answer is out of range or the questionnaire is not asked.
    pub fn questionnaire(
        &self,
        at: Option<(usize, usize)>,
        answers: &serde_json::Map<String, serde_json::Value>,
    ) -> Result<(), SessionError> {
        let mut st = self.lock();
        if st.ended {
            return Err(SessionError::Over);
        }
        if st.paused {
            return Err(SessionError::Paused);
        }
        // Answered already (a second send before the stage moved on): not asked any more.
        let answered = match at {
            Some(at) => st.answered.contains(&at),
            None => st.end_answered,
        };
        let (items, line) = match (st.stage, at) {
            _ if answered => return Err(SessionError::NotAsked),
            (Stage::Episode { block, episode }, Some(at)) if at == (block, episode) => {
                let checked = check_answers(&self.study.questionnaire.episode, answers)?;
                (
                    checked.clone(),
                    ResponseLine::Episode {
                        block,
                        episode,
                        answers: checked,
                        think_ms: st.shown.elapsed().as_millis() as u64,
                        at_ms: now_ms(),
                    },
                )
            }
            (Stage::End, None) => {
                let checked = check_answers(&self.study.questionnaire.end, answers)?;
                (
                    checked.clone(),
                    ResponseLine::End {
                        answers: checked,
                        think_ms: st.shown.elapsed().as_millis() as u64,
                        at_ms: now_ms(),
                    },
                )
            }
            _ => return Err(SessionError::NotAsked),
        };
        st.responses.write(&line)?;
        match at {
            Some(at) => {
                st.answered.insert(at);
            }
            None => st.end_answered = true,
        }
        st.questionnaires += 1;
        st.last_answers = shown(&items);
        self.changed.notify_all();
        Ok(())
    }

    /// The experimenter pauses (`true`) or lets the session go on (`false`): written first.
    pub fn pause(&self, paused: bool) -> Result<(), SessionError> {
        let mut st = self.lock();
        if st.ended {
            return Err(SessionError::Over);
        }
        if st.paused != paused {
            st.responses.write(&ResponseLine::Paused {
                paused,
                at_ms: now_ms(),
            })?;
            st.paused = paused;
        }
        self.changed.notify_all();
        Ok(())
    }

    /// The experimenter ends the session: written first; a question being asked is answered
    /// with "quit" (so the block's log ends with the quit line), a questionnaire is withdrawn.
    pub fn end(&self) -> Result<(), SessionError> {
        let mut st = self.lock();
        if st.ended {
            return Ok(());
        }
        st.responses
            .write(&ResponseLine::Ended { at_ms: now_ms() })?;
        st.ended = true;
        if let (Some(hub), Some(tx)) = (&st.hub, &st.answers_tx)
            && let Some(q) = hub.question()
        {
            quit(tx, &q);
        }
        self.changed.notify_all();
        Ok(())
    }

    /// Waits until `done` holds of the state (or the session ends); returns whether it ended.
    fn wait(&self, mut done: impl FnMut(&State) -> bool) -> bool {
        let mut st = self.lock();
        while !st.ended && !done(&st) {
            st = self
                .changed
                .wait(st)
                .unwrap_or_else(PoisonError::into_inner);
        }
        st.ended
    }

    /// Runs the participant's study to its end: consent, each block not yet done (resumed
    /// from its log), the end questionnaire. Returns once it is done or ended; an error stops
    /// it (and is shown to the experimenter).
    pub fn run(self: &Arc<Self>) -> Result<(), SessionError> {
        let outcome = self.run_blocks();
        let mut st = self.lock();
        if let Err(e) = &outcome {
            st.error = Some(e.to_string());
        }
        st.hub = None;
        st.answers_tx = None;
        self.set_stage(&mut st, Stage::Done);
        outcome
    }

    fn run_blocks(self: &Arc<Self>) -> Result<(), SessionError> {
        if self.wait(|st| st.consented) {
            return Ok(());
        }
        for (block, name) in self.record.blocks.iter().enumerate() {
            if self.lock().done_blocks.contains(&block) {
                continue;
            }
            let Some(condition) = self.study.condition(name) else {
                continue;
            };
            let opts = condition.run_options(self.record.number);
            let quit = self.block(block, &opts, condition.offered)?;
            let mut st = self.lock();
            st.responses
                .write(&ResponseLine::BlockDone { block, ended: quit })?;
            st.done_blocks.insert(block);
            if let Some(hub) = st.hub.take() {
                hub.set_interlude(true);
            }
            st.answers_tx = None;
            if quit || st.ended {
                return Ok(());
            }
        }
        if !self.study.questionnaire.end.is_empty() {
            let mut st = self.lock();
            if !st.end_answered && !st.ended {
                self.set_stage(&mut st, Stage::End);
                drop(st);
                self.wait(|st| st.end_answered);
            }
        }
        Ok(())
    }

    /// Teaches block `block` with the run `opts`; whether it ended by a quit.
    fn block(
        self: &Arc<Self>,
        block: usize,
        opts: &RunOptions,
        offered: crate::teacher::web::Offered,
    ) -> Result<bool, SessionError> {
        let path = block_log(&self.dir, block);
        let header = opts.header();
        let (replay, log) = if path.exists() {
            repair(&path)?;
            (Some(Replay::open(&path, &header)?), Log::append(&path)?)
        } else {
            (None, Log::create(&path, &header)?)
        };
        let hub = Arc::new(Hub::new(opts, Some(path.display().to_string())));
        hub.set_offered(offered);
        let (tx, rx) = mpsc::channel();
        hub.set_answers(tx.clone());
        let board = StudyBoard {
            hub: HubBoard(hub.clone()),
            participant: self.clone(),
            answers: tx.clone(),
        };
        let live = WebTeacher::new(Box::new(board), rx, Some(log))
            .offering(offered)
            .timing();
        let mut teacher = StudyTeacher {
            replay,
            live,
            participant: self.clone(),
        };
        {
            let mut st = self.lock();
            st.hub = Some(hub.clone());
            st.answers_tx = Some(tx);
            self.set_stage(&mut st, Stage::Teaching { block, episode: 0 });
        }
        let mut agent = LocalAgent::new(opts).map_err(|source| SessionError::Run {
            block: block + 1,
            source,
        })?;
        let mut observer = (
            Screen(hub.clone()),
            Gate {
                participant: self.clone(),
                block,
                hub: hub.clone(),
            },
        );
        let outcome = run::run_observed(opts, &mut agent, &mut teacher, &mut observer);
        let end = crate::web::end_of(
            outcome
                .as_ref()
                .map_err(|e| e as &(dyn std::error::Error + 'static)),
        );
        hub.set_interlude(true);
        hub.finish(end);
        let outcome = outcome.map_err(|source| SessionError::Run {
            block: block + 1,
            source,
        })?;
        Ok(outcome.quit)
    }
}

/// A questionnaire's answers as the experimenter's page shows them.
fn shown(answers: &[(String, super::config::Response)]) -> Vec<(String, String)> {
    answers
        .iter()
        .map(|(id, r)| {
            let v = match r {
                super::config::Response::Likert(v) => v.to_string(),
                super::config::Response::Text(t) => t.clone(),
            };
            (id.clone(), v)
        })
        .collect()
}

/// Sends "quit" as the answer to `question` (its verdict goes nowhere).
fn quit(answers: &Sender<Answer>, question: &Question) {
    let (verdict, _) = mpsc::channel();
    let _ = answers.send(Answer {
        question: question.id,
        input: Input::Quit,
        verdict,
    });
}

/// The board of a study's web teacher: the pendant's, and the participant's think times; a
/// question asked once the session is ended is answered with "quit" at once.
struct StudyBoard {
    hub: HubBoard,
    participant: Arc<Participant>,
    answers: Sender<Answer>,
}

impl Board for StudyBoard {
    fn ask(&self, question: Option<&Question>) {
        self.hub.ask(question);
        let mut st = self.participant.lock();
        match question {
            Some(q) => {
                st.shown = Instant::now();
                if st.ended {
                    quit(&self.answers, q);
                }
            }
            None => {
                st.answers += 1;
                let ms = st.shown.elapsed().as_millis() as u64;
                st.thinks.push(ms);
            }
        }
    }
}

/// The teacher of a block: the log's steps while there are any, then the person; once the
/// experimenter has ended the session, a quit.
struct StudyTeacher {
    replay: Option<Replay>,
    live: WebTeacher,
    participant: Arc<Participant>,
}

impl Teach for StudyTeacher {
    fn reply(&mut self, view: &View<'_>, rng: &mut XorShiftRng) -> Result<Reply, TeachError> {
        if let Some(replay) = &mut self.replay {
            if replay.remaining() > 0 {
                let reply = replay.reply(view, rng)?;
                if replay.remaining() == 0
                    && let Some(last) = replay.last_replayed()
                    && last.ended_episode
                {
                    self.live.ended_before(last.episode);
                }
                self.participant.lock().answers += 1;
                return Ok(reply);
            }
            self.replay = None;
        }
        if self.participant.lock().ended {
            return self.live.end_session(view);
        }
        self.live.reply(view, rng)
    }
}

/// The observer that keeps the participant's stage, and holds the run after an episode until
/// its questionnaire is answered.
struct Gate {
    participant: Arc<Participant>,
    block: usize,
    hub: Arc<Hub>,
}

impl<A: ?Sized> Observe<A> for Gate {
    fn episode(&mut self, record: &EpisodeRecord, _agent: &A) {
        let p = &self.participant;
        let (block, episode) = (self.block, record.episode - 1);
        let asks = !p.study.questionnaire.episode.is_empty();
        let mut st = p.lock();
        if !st.learnt.contains(&(block, episode)) {
            let line = ResponseLine::Learnt {
                block,
                episode,
                record: serde_json::to_string(record).unwrap_or_default(),
            };
            // An observer cannot stop the run: a failed write is the experimenter's to see
            // (the report then names the episode it lacks).
            match st.responses.write(&line) {
                Ok(()) => {
                    st.learnt.insert((block, episode));
                }
                Err(e) => st.error = Some(e.to_string()),
            }
        }
        if asks && !st.answered.contains(&(block, episode)) && !st.ended {
            p.set_stage(&mut st, Stage::Episode { block, episode });
            drop(st);
            self.hub.set_interlude(true);
            p.wait(|st| st.answered.contains(&(block, episode)));
            self.hub.set_interlude(false);
            st = p.lock();
        }
        let next = Stage::Teaching {
            block,
            episode: episode + 1,
        };
        p.set_stage(&mut st, next);
    }
}
