//! What the server holds: the page's state, who teaches, and the live streams. The run thread
//! writes it (as the run's [`Observe`]r and the teacher's [`Board`]); the request threads read
//! it. One mutex, one condition variable: every change bumps the revision and wakes the
//! streams, which send the state of the newest revision (a slow page skips revisions, it never
//! falls behind).

use crate::run::{EpisodeRecord, Observe, RunOptions, Seen};
use crate::teacher::web::{Answer, Board, Question};
use crate::teacher::{ActionName, Feedback};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::mpsc::Sender;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};
use tutelage_core::{Action, Bumps};

/// What the run is doing, as the page says it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// The run has not reached its first step.
    Starting,
    /// The teacher is asked: the page takes answers.
    Asking,
    /// The robot learns or moves (or plays out an ended episode).
    Working,
    /// The session is over.
    Finished,
}

/// The world as the page draws it.
#[derive(Clone, Debug, Serialize)]
pub struct World {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Colour index per cell, row-major (0 white, 1 blue, 2 orange, 3 yellow, 4 green).
    pub cells: Vec<usize>,
}

/// The run's fixed facts.
#[derive(Clone, Debug, Serialize)]
pub struct RunInfo {
    /// Episodes the learner held before this run (a robot that is continued): the run's
    /// episodes are numbered from `first_episode` (0 for a run from scratch).
    pub first_episode: usize,
    /// Episodes in the run.
    pub episodes: usize,
    /// Steps per episode at most.
    pub max_steps: usize,
    /// The seed.
    pub seed: u64,
    /// Whether the teacher is asked only while the learner's metrics are not yet good.
    pub request_feedback: bool,
    /// Whether the robot takes an instructed action instead of the one it announced.
    pub follow_instructions: bool,
    /// The log file, if any.
    pub log: Option<String>,
}

/// Where the robot is.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct At {
    /// Episode, from 0.
    pub episode: usize,
    /// Step, from 0.
    pub step: usize,
    /// State.
    pub state: usize,
    /// Announced action.
    pub announced: ActionName,
    /// Whether the teacher is asked on this step.
    pub asked: bool,
}

/// Feedback counts.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Given {
    /// Action instructions.
    pub instructions: usize,
    /// Scores (zero scores included: they are answers, though they change nothing).
    pub scores: usize,
    /// Steps the teacher was asked and gave no feedback (an ended episode's steps included).
    pub nothing: usize,
}

impl Given {
    fn count(&mut self, feedback: Option<Feedback>) {
        match feedback {
            Some(Feedback::Instruction { .. }) => self.instructions += 1,
            Some(Feedback::Score { .. }) => self.scores += 1,
            Some(Feedback::None) => self.nothing += 1,
            None => {}
        }
    }
}

/// The last feedback the robot learnt.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Last {
    /// Episode, from 0.
    pub episode: usize,
    /// Step, from 0.
    pub step: usize,
    /// State.
    pub state: usize,
    /// The feedback (`null`: the teacher was not asked).
    pub feedback: Option<Feedback>,
}

/// How the session ended.
#[derive(Clone, Debug, Serialize)]
pub struct End {
    /// The teacher quit.
    pub quit: bool,
    /// Episodes completed.
    pub episodes: usize,
    /// The error that stopped the run, if one did.
    pub error: Option<String>,
}

/// Everything the page shows (`GET /api/state` and every event of `/api/events`).
#[derive(Clone, Debug, Serialize)]
pub struct Page {
    /// Bumped by every change.
    pub rev: u64,
    /// The world.
    pub world: World,
    /// The run's options.
    pub run: RunInfo,
    /// What the run is doing.
    pub phase: Phase,
    /// The question being asked, if any.
    pub question: Option<Question>,
    /// Where the robot is (`null` before the first step).
    pub at: Option<At>,
    /// The learner's weights (white, blue, orange, yellow, green).
    pub weights: Vec<f32>,
    /// The action the learner would announce in each cell (its greedy policy, bumps left out).
    pub greedy: Vec<ActionName>,
    /// The learner's soft value `V(s)` of each cell.
    pub values: Vec<f32>,
    /// Feedback given in the current episode.
    pub given: Given,
    /// Feedback given in the whole session.
    pub total: Given,
    /// The last feedback the robot learnt.
    pub last: Option<Last>,
    /// One record per completed episode (metrics, effort, weights).
    pub history: Vec<EpisodeRecord>,
    /// How the session ended, once it has.
    pub end: Option<End>,
    /// The page should load again: a study shows another page now (a questionnaire, the
    /// next block). Absent from the JSON when false (always, outside a study).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub interlude: bool,
    /// The feedback kinds the session takes, when not both (a study's condition); absent
    /// from the JSON otherwise. The page hides the controls of a kind not taken.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub offered: Option<crate::teacher::web::Offered>,
}

impl Page {
    fn new(opts: &RunOptions, log: Option<String>) -> Self {
        let grid = &opts.grid;
        Page {
            rev: 1,
            world: World {
                rows: grid.rows(),
                cols: grid.cols(),
                cells: grid.kinds().iter().map(|&k| usize::from(k)).collect(),
            },
            run: RunInfo {
                first_episode: opts.first_episode,
                episodes: opts.episodes,
                max_steps: opts.max_steps,
                seed: opts.seed,
                request_feedback: opts.request_feedback,
                follow_instructions: opts.follow_instructions,
                log,
            },
            phase: Phase::Starting,
            question: None,
            at: None,
            weights: vec![0.0; 5],
            greedy: vec![ActionName(Action::Stay); grid.len()],
            values: vec![0.0; grid.len()],
            given: Given::default(),
            total: Given::default(),
            last: None,
            history: Vec::new(),
            end: None,
            interlude: false,
            offered: None,
        }
    }

    fn learner(&mut self, seen: &Seen<'_>) {
        let (grid, policy) = (seen.grid, seen.policy);
        self.weights = crate::world_weights(grid, &seen.weights).to_vec();
        // A cell the planner cannot answer for cannot exist (the policy is the grid's); the
        // page then shows Stay and 0 rather than stopping the run.
        self.greedy = (0..grid.len())
            .map(|s| ActionName(policy.greedy(grid, s, Bumps::Avoid).unwrap_or(Action::Stay)))
            .collect();
        self.values = (0..grid.len())
            .map(|s| policy.v(s).unwrap_or(0.0))
            .collect();
    }
}

/// The role of a page: the one that teaches, or one that watches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Its answers are taken.
    Teacher,
    /// It shows the session read-only.
    Viewer,
}

struct Stream {
    client: String,
    /// Which load of the page (a reload is another).
    load: String,
    sent: u64,
}

struct State {
    page: Page,
    json: Option<Arc<str>>,
    controller: Option<String>,
    streams: BTreeMap<u64, Stream>,
    next_stream: u64,
}

impl State {
    fn bump(&mut self) {
        self.page.rev += 1;
        self.json = None;
    }

    fn role(&self, client: &str) -> Role {
        if self.controller.as_deref() == Some(client) {
            Role::Teacher
        } else {
            Role::Viewer
        }
    }

    fn json(&mut self) -> Arc<str> {
        if let Some(j) = &self.json {
            return j.clone();
        }
        // A page of numbers and names always serialises; the fallback keeps the stream alive.
        let j: Arc<str> = serde_json::to_string(&self.page)
            .unwrap_or_else(|_| "null".into())
            .into();
        self.json = Some(j.clone());
        j
    }

    fn envelope(&mut self, client: &str) -> String {
        let role = match self.role(client) {
            Role::Teacher => "teacher",
            Role::Viewer => "viewer",
        };
        let teaching = self.controller.is_some();
        format!(
            r#"{{"role":"{role}","teaching":{teaching},"state":{}}}"#,
            self.json()
        )
    }

    /// Nobody teaches once the teaching page has no stream left: the next page to open
    /// teaches, and the watching ones say that nobody does (they may take over).
    fn release_if_gone(&mut self) {
        let gone = self
            .controller
            .as_ref()
            .is_some_and(|c| !self.streams.values().any(|s| &s.client == c));
        if gone {
            self.controller = None;
            self.bump();
        }
    }
}

/// What a live stream does next.
pub enum Next {
    /// Send this revision's message.
    Send(u64, String),
    /// Nothing new: send a heartbeat.
    Idle,
    /// The page left: close the stream.
    Closed,
}

/// The shared state.
pub struct Hub {
    state: Mutex<State>,
    changed: Condvar,
    answers: Mutex<Option<Sender<Answer>>>,
}

/// How long [`Hub::finish`] waits for the open pages to receive the end.
const FINISH_WAIT: Duration = Duration::from_secs(3);

impl Hub {
    /// The hub of a run with `opts`, logging to `log`.
    pub fn new(opts: &RunOptions, log: Option<String>) -> Self {
        Hub {
            state: Mutex::new(State {
                page: Page::new(opts, log),
                json: None,
                controller: None,
                streams: BTreeMap::new(),
                next_stream: 0,
            }),
            changed: Condvar::new(),
            answers: Mutex::new(None),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A request thread that panicked left a consistent state: every change is one
        // assignment under the lock.
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn change(&self, f: impl FnOnce(&mut State)) {
        let mut st = self.lock();
        f(&mut st);
        st.bump();
        drop(st);
        self.changed.notify_all();
    }

    /// The run continues a learner that held `first_episode` episodes (known only once a
    /// robot across a link has said what it holds, after the page is served).
    pub fn set_first_episode(&self, first_episode: usize) {
        self.change(|st| st.page.run.first_episode = first_episode);
    }

    /// Where answers go from now on.
    pub fn set_answers(&self, answers: Sender<Answer>) {
        *self.answers.lock().unwrap_or_else(PoisonError::into_inner) = Some(answers);
    }

    /// Where answers go, while a teacher takes them.
    pub fn answers(&self) -> Option<Sender<Answer>> {
        self.answers
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// The state as `client` sees it: `{"role": ..., "state": {...}}`.
    pub fn envelope(&self, client: &str) -> String {
        self.lock().envelope(client)
    }

    /// The question being asked, if any.
    pub fn question(&self) -> Option<Question> {
        self.lock().page.question
    }

    /// The episodes completed so far (their records).
    pub fn history(&self) -> Vec<EpisodeRecord> {
        self.lock().page.history.clone()
    }

    /// The session takes only the feedback `offered`: the page is told (when it is not
    /// both kinds), and hides the other kind's controls.
    pub fn set_offered(&self, offered: crate::teacher::web::Offered) {
        let shown = (offered != crate::teacher::web::Offered::ALL).then_some(offered);
        self.change(|st| st.page.offered = shown);
    }

    /// Whether the page should load again (a study shows another page now).
    pub fn interlude(&self) -> bool {
        self.lock().page.interlude
    }

    /// Whether the page should load again (`interlude`: a study shows another page now).
    pub fn set_interlude(&self, interlude: bool) {
        self.change(|st| st.page.interlude = interlude);
    }

    /// Why `client` cannot answer `question` now, if it cannot.
    pub fn check_answer(
        &self,
        client: &str,
        question: u64,
    ) -> Result<(), crate::teacher::web::Refused> {
        use crate::teacher::web::Refused;
        let st = self.lock();
        if st.page.end.is_some() {
            return Err(Refused::Over);
        }
        if st.role(client) != Role::Teacher {
            return Err(Refused::ReadOnly);
        }
        match st.page.question {
            None => Err(Refused::NotAsking),
            Some(q) if q.id != question => Err(Refused::Stale),
            Some(_) => Ok(()),
        }
    }

    /// `client` teaches from now on; any other page watches.
    pub fn take_over(&self, client: &str) {
        self.change(|st| st.controller = Some(client.to_string()));
    }

    /// A live stream for `client`'s page load `load` opens: its id. The first page, or any
    /// page while nobody teaches, becomes the teacher.
    pub fn open_stream(&self, client: &str, load: &str) -> u64 {
        let mut st = self.lock();
        let id = st.next_stream;
        st.next_stream += 1;
        st.streams.insert(
            id,
            Stream {
                client: client.to_string(),
                load: load.to_string(),
                sent: 0,
            },
        );
        if st.controller.is_none() {
            st.controller = Some(client.to_string());
            st.bump();
        }
        drop(st);
        self.changed.notify_all();
        id
    }

    /// The stream `id` is closed.
    pub fn close_stream(&self, id: u64) {
        let mut st = self.lock();
        st.streams.remove(&id);
        st.release_if_gone();
        drop(st);
        self.changed.notify_all();
    }

    /// The page load `load` of `client` is going away (closed or reloading): its streams
    /// are forgotten at once, so that a page opened next can teach without waiting for a
    /// failed write. A reloaded page comes back with the same client id and still teaches.
    pub fn leave(&self, client: &str, load: &str) {
        let mut st = self.lock();
        st.streams
            .retain(|_, s| s.client != client || s.load != load);
        st.release_if_gone();
        drop(st);
        self.changed.notify_all();
    }

    /// Waits until there is a revision newer than the one stream `id` sent, or `timeout`.
    pub fn next_for(&self, id: u64, timeout: Duration) -> Next {
        let deadline = Instant::now() + timeout;
        let mut st = self.lock();
        loop {
            let Some(stream) = st.streams.get(&id) else {
                return Next::Closed;
            };
            if st.page.rev > stream.sent {
                let client = stream.client.clone();
                return Next::Send(st.page.rev, st.envelope(&client));
            }
            let now = Instant::now();
            if now >= deadline {
                return Next::Idle;
            }
            st = self
                .changed
                .wait_timeout(st, deadline - now)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }

    /// Stream `id` has sent revision `rev`.
    pub fn sent(&self, id: u64, rev: u64) {
        if let Some(s) = self.lock().streams.get_mut(&id) {
            s.sent = s.sent.max(rev);
        }
        self.changed.notify_all();
    }

    /// The session is over: every page is told how, and this waits (a few seconds at most)
    /// until every open page has been sent it.
    pub fn finish(&self, mut end: End) {
        self.change(|st| {
            if end.error.is_some() {
                end.episodes = st.page.history.len();
            }
            st.page.phase = Phase::Finished;
            st.page.question = None;
            st.page.end = Some(end);
        });
        let deadline = Instant::now() + FINISH_WAIT;
        let mut st = self.lock();
        loop {
            let rev = st.page.rev;
            if st.streams.values().all(|s| s.sent >= rev) {
                return;
            }
            let now = Instant::now();
            if now >= deadline {
                return;
            }
            st = self
                .changed
                .wait_timeout(st, deadline - now)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }
}

/// The run's observer that keeps the page's picture of the learner.
pub struct Screen(pub Arc<Hub>);

impl<A: ?Sized> Observe<A> for Screen {
    fn step(&mut self, seen: &Seen<'_>) {
        self.0.change(|st| {
            let page = &mut st.page;
            if seen.step == 0 {
                page.given = Given::default();
            }
            page.at = Some(At {
                episode: seen.episode,
                step: seen.step,
                state: seen.state,
                announced: ActionName(seen.announced),
                asked: seen.asked,
            });
            page.learner(seen);
            page.phase = Phase::Working;
        });
    }

    fn learnt(&mut self, seen: &Seen<'_>, feedback: Option<Feedback>) {
        self.0.change(|st| {
            let page = &mut st.page;
            page.learner(seen);
            page.given.count(feedback);
            page.total.count(feedback);
            page.last = Some(Last {
                episode: seen.episode,
                step: seen.step,
                state: seen.state,
                feedback,
            });
        });
    }

    fn episode(&mut self, record: &EpisodeRecord, _agent: &A) {
        self.0.change(|st| st.page.history.push(record.clone()));
    }
}

/// The teacher's board: the question goes on the page.
pub struct HubBoard(pub Arc<Hub>);

impl Board for HubBoard {
    fn ask(&self, question: Option<&Question>) {
        self.0.change(|st| {
            st.page.question = question.copied();
            if st.page.phase != Phase::Finished {
                st.page.phase = if question.is_some() {
                    Phase::Asking
                } else {
                    Phase::Working
                };
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::HostGrid;
    use crate::teacher::web::Refused;

    fn hub() -> Hub {
        Hub::new(&RunOptions::paper(HostGrid::builtin(1).unwrap()), None)
    }

    fn role(hub: &Hub, client: &str) -> (String, bool) {
        let v: serde_json::Value = serde_json::from_str(&hub.envelope(client)).unwrap();
        (
            v["role"].as_str().unwrap().to_string(),
            v["teaching"] == true,
        )
    }

    #[test]
    fn the_first_page_teaches_the_others_watch_until_they_take_over() {
        let hub = hub();
        assert_eq!(role(&hub, "a"), ("viewer".into(), false));
        let a1 = hub.open_stream("a", "1");
        let b1 = hub.open_stream("b", "1");
        assert_eq!(role(&hub, "a"), ("teacher".into(), true));
        assert_eq!(role(&hub, "b"), ("viewer".into(), true));
        // A reload: the new load's stream opens before the old one's leaves; still teaching.
        let a2 = hub.open_stream("a", "2");
        hub.leave("a", "1");
        hub.close_stream(a1);
        assert_eq!(role(&hub, "a"), ("teacher".into(), true));
        hub.take_over("b");
        assert_eq!(role(&hub, "a"), ("viewer".into(), true));
        assert_eq!(role(&hub, "b"), ("teacher".into(), true));
        // The teaching page goes away: nobody teaches, the next page to open does.
        hub.leave("b", "1");
        assert_eq!(role(&hub, "a"), ("viewer".into(), false));
        hub.close_stream(b1);
        let c1 = hub.open_stream("c", "1");
        assert_eq!(role(&hub, "c"), ("teacher".into(), true));
        assert_eq!(role(&hub, "a"), ("viewer".into(), true));
        assert!(matches!(hub.next_for(a2, Duration::ZERO), Next::Send(..)));
        hub.close_stream(c1);
        assert!(matches!(hub.next_for(c1, Duration::ZERO), Next::Closed));
    }

    #[test]
    fn answers_are_refused_with_their_reason() {
        let hub = Arc::new(hub());
        hub.open_stream("a", "1");
        assert_eq!(hub.check_answer("b", 1), Err(Refused::ReadOnly));
        assert_eq!(hub.check_answer("a", 1), Err(Refused::NotAsking));
        let q = Question {
            id: 3,
            episode: 0,
            step: 0,
            state: 20,
            announced: ActionName(Action::Up),
        };
        HubBoard(hub.clone()).ask(Some(&q));
        assert_eq!(hub.check_answer("a", 2), Err(Refused::Stale));
        assert_eq!(hub.check_answer("a", 3), Ok(()));
        HubBoard(hub.clone()).ask(None);
        assert_eq!(hub.check_answer("a", 3), Err(Refused::NotAsking));
        hub.finish(End {
            quit: true,
            episodes: 0,
            error: None,
        });
        assert_eq!(hub.check_answer("a", 3), Err(Refused::Over));
    }
}
