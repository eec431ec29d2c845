//! The study's HTTP server: the start page, one teaching session per participant, and the
//! experimenter's page, each behind a token of its own.
//!
//! Every request passes the web pendant's site checks ([`Guard::check_site`]: `Host`,
//! `Origin`, `Sec-Fetch-Site`), then its `?token=` says who it is: the start page's token,
//! the experimenter's, or one participant's (`403` for any other; nothing changes). A
//! participant's token reaches only that participant's session: the pendant's routes
//! ([`crate::web`]) are served from their current block's hub, and a POST naming another
//! participant (`"participant"` in its body) is refused.
//!
//! | token | route | what |
//! | --- | --- | --- |
//! | start | `GET /` | the start page: the welcome, a field for the participant code |
//! | start | `POST /api/join` | `{"code"}`: a new participant; `200 {"token"}`, `409` a code taken, `422` a code not allowed |
//! | experimenter | `GET /` | the experimenter's page |
//! | experimenter | `GET /api/participants` | `{"title", "conditions", "participants": [Status]}` ([`super::session::Status`]) |
//! | experimenter | `POST /api/control` | `{"participant", "action": "pause" / "resume" / "end"}` |
//! | participant | `GET /` | the pendant while a block is taught, the study page otherwise |
//! | participant | `GET /api/study` | where the participant is: stage, texts, the questionnaire's items |
//! | participant | `POST /api/consent` | `{"participant"}`: agrees to the consent text |
//! | participant | `POST /api/questionnaire` | `{"participant", "block", "episode", "answers": {id: value}}` (`block` and `episode` absent or null for the end one) |
//! | participant | the pendant's routes | while a block is taught (an answer is refused while paused) |
//! | any | `GET /study.js`, `GET /study.css` | the study pages' script and style |

use super::assign;
use super::config::{Study, code_ok};
use super::log::{self, LogError, ParticipantRecord};
use super::session::{Participant, SessionError, Stage};
use crate::web::http::{self, Guard, query_value, same_bytes};
use crate::web::{self, Bound, WebError};
use serde::Deserialize;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};
use tiny_http::{Method, Request};

const PAGE: &str = include_str!("assets/study.html");
const JS: &str = include_str!("assets/study.js");
const CSS: &str = include_str!("assets/study.css");

/// The largest study request body (a questionnaire's free text).
const MAX_BODY: usize = 64 * 1024;

/// Why the study cannot be served.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The output directory cannot be used.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The server cannot start.
    #[error(transparent)]
    Web(#[from] WebError),
    /// A participant in the output directory belongs to no condition of the study.
    #[error(
        "participant {code} was assigned condition {condition:?}, which the study does not have"
    )]
    UnknownCondition {
        /// The participant.
        code: String,
        /// The condition.
        condition: String,
    },
}

/// Why a new participant is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JoinError {
    /// The code is taken.
    #[error(
        "participant code {code} is already taken: enter your own code, or open the link you were given"
    )]
    Taken {
        /// The code.
        code: String,
    },
    /// The code is not a code.
    #[error("a participant code is 1 to 32 letters, digits, - or _")]
    BadCode,
    /// The study lists its codes and this is not one of them.
    #[error("participant code {code} is not one of this study's: check the code you were given")]
    NotListed {
        /// The code.
        code: String,
    },
    /// The participant's files cannot be written: nobody joined.
    #[error("cannot write the participant's files: {0}")]
    Write(String),
}

struct Inner {
    study: Arc<Study>,
    dir: PathBuf,
    guard: Guard,
    start_token: String,
    experimenter_token: String,
    participants: Mutex<Vec<Arc<Participant>>>,
}

/// A study being served.
pub struct StudyServer {
    inner: Arc<Inner>,
    addr: SocketAddr,
    base: String,
}

/// Who a token is.
enum Who {
    Start,
    Experimenter,
    Participant(Arc<Participant>),
}

impl StudyServer {
    /// Serves `study` (whose file's text is `study_text`) on `listen`, writing into `dir`. A
    /// `dir` that holds this study's output already is resumed: every participant in it goes
    /// on where their files end, with the tokens they had. A `dir` holding another study's
    /// output is refused.
    pub fn start(
        study: Study,
        study_text: &str,
        dir: &Path,
        listen: &str,
    ) -> Result<StudyServer, ServeError> {
        let study = Arc::new(study);
        log::open_dir(dir, study_text)?;
        let experimenter_token = log::token(dir, "experimenter.token", &web::random_token()?)?;
        let start_token = log::token(dir, "start.token", &web::random_token()?)?;
        let mut participants = Vec::new();
        for record in log::participants(dir)? {
            if let Some(name) = record
                .blocks
                .iter()
                .find(|name| study.condition(name).is_none())
            {
                return Err(ServeError::UnknownCondition {
                    code: record.code.clone(),
                    condition: name.clone(),
                });
            }
            let pdir = log::participant_dir(dir, &record.code);
            participants.push(Arc::new(Participant::open(study.clone(), record, pdir)?));
        }
        let Bound {
            server,
            addr,
            name,
            base,
        } = web::bind(listen)?;
        let inner = Arc::new(Inner {
            study,
            dir: dir.to_path_buf(),
            guard: Guard::new(String::new(), addr.port(), name),
            start_token,
            experimenter_token,
            participants: Mutex::new(Vec::new()),
        });
        for p in participants {
            spawn(&p);
            inner.lock().push(p);
        }
        let served = inner.clone();
        std::thread::spawn(move || {
            for request in server.incoming_requests() {
                let inner = served.clone();
                std::thread::spawn(move || inner.handle(request));
            }
        });
        Ok(StudyServer { inner, addr, base })
    }

    /// The start page's URL (participants enter their code there).
    pub fn start_url(&self) -> String {
        format!("{}/?token={}", self.base, self.inner.start_token)
    }

    /// The experimenter page's URL.
    pub fn experimenter_url(&self) -> String {
        format!("{}/?token={}", self.base, self.inner.experimenter_token)
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Adds participant `code` as if they had entered it on the start page; their link.
    pub fn join(&self, code: &str) -> Result<String, JoinError> {
        let token = self.inner.join(code)?;
        Ok(format!("{}/?token={token}", self.base))
    }

    /// Each participant's code and link, in order of arrival.
    pub fn links(&self) -> Vec<(String, String)> {
        self.inner
            .lock()
            .iter()
            .map(|p| {
                (
                    p.record.code.clone(),
                    format!("{}/?token={}", self.base, p.record.token),
                )
            })
            .collect()
    }
}

impl Inner {
    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<Arc<Participant>>> {
        self.participants
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
    }

    fn join(&self, code: &str) -> Result<String, JoinError> {
        if !code_ok(code) {
            return Err(JoinError::BadCode);
        }
        if !self.study.codes.is_empty() && !self.study.codes.iter().any(|c| c == code) {
            return Err(JoinError::NotListed {
                code: code.to_string(),
            });
        }
        // Under the lock: two arrivals get two numbers, one code one participant.
        let mut list = self.lock();
        if list.iter().any(|p| p.record.code == code)
            || log::participant_dir(&self.dir, code).exists()
        {
            return Err(JoinError::Taken {
                code: code.to_string(),
            });
        }
        let number = list.len();
        let blocks = assign::blocks(self.study.assignment, self.study.conditions.len(), number)
            .into_iter()
            .map(|i| self.study.conditions[i].name().to_string())
            .collect();
        let token = web::random_token().map_err(|e| JoinError::Write(e.to_string()))?;
        let record = ParticipantRecord {
            code: code.to_string(),
            number,
            token: token.clone(),
            blocks,
        };
        log::create_participant(&self.dir, &record).map_err(|e| JoinError::Write(e.to_string()))?;
        let pdir = log::participant_dir(&self.dir, code);
        let p = Participant::open(self.study.clone(), record, pdir)
            .map_err(|e| JoinError::Write(e.to_string()))?;
        let p = Arc::new(p);
        spawn(&p);
        list.push(p);
        Ok(token)
    }

    fn who(&self, token: &str) -> Option<Who> {
        let is = |t: &str| same_bytes(token.as_bytes(), t.as_bytes());
        if is(&self.start_token) {
            return Some(Who::Start);
        }
        if is(&self.experimenter_token) {
            return Some(Who::Experimenter);
        }
        self.lock()
            .iter()
            .find(|p| is(&p.record.token))
            .cloned()
            .map(Who::Participant)
    }

    fn handle(&self, request: Request) {
        let url = request.url().to_string();
        let (path, query) = url.split_once('?').unwrap_or((url.as_str(), ""));
        if let Err(why) = self.guard.check_site(&request) {
            return http::text(request, 403, why.message());
        }
        let token = query_value(query, "token").unwrap_or("");
        let Some(who) = self.who(token) else {
            return http::text(
                request,
                403,
                "forbidden: open the link you were given, with its token",
            );
        };
        match (request.method(), path) {
            (Method::Get, "/study.js") => {
                return http::respond(request, 200, "text/javascript; charset=utf-8", JS);
            }
            (Method::Get, "/study.css") => {
                return http::respond(request, 200, "text/css; charset=utf-8", CSS);
            }
            _ => {}
        }
        match who {
            Who::Start => self.start_routes(request, path, token),
            Who::Experimenter => self.experimenter_routes(request, path, token),
            Who::Participant(p) => self.participant_routes(&p, request, path, query, token),
        }
    }

    fn page(request: Request, page: &str, token: &str) {
        let html = PAGE.replace("{{TOKEN}}", token).replace("{{PAGE}}", page);
        http::respond(request, 200, "text/html; charset=utf-8", html);
    }

    fn start_routes(&self, mut request: Request, path: &str, token: &str) {
        match (request.method(), path) {
            (Method::Get, "/") => Self::page(request, "start", token),
            (Method::Get, "/api/study") => {
                let body = serde_json::json!({
                    "page": "start",
                    "title": self.study.title,
                    "texts": self.study.texts,
                });
                http::json(request, 200, body.to_string());
            }
            (Method::Post, "/api/join") => {
                #[derive(Deserialize)]
                struct Join {
                    code: String,
                }
                let join = match read::<Join>(&mut request) {
                    Ok(j) => j,
                    Err((status, why)) => return http::text(request, status, &why),
                };
                match self.join(join.code.trim()) {
                    Ok(token) => http::json(
                        request,
                        200,
                        serde_json::json!({ "token": token }).to_string(),
                    ),
                    Err(e) => {
                        let status = match e {
                            JoinError::Taken { .. } => 409,
                            JoinError::Write(_) => 500,
                            JoinError::BadCode | JoinError::NotListed { .. } => 422,
                        };
                        refuse(request, status, &e.to_string());
                    }
                }
            }
            _ => http::text(request, 404, "not found"),
        }
    }

    fn experimenter_routes(&self, mut request: Request, path: &str, token: &str) {
        match (request.method(), path) {
            (Method::Get, "/") => Self::page(request, "experimenter", token),
            (Method::Get, "/api/participants") => {
                let statuses: Vec<_> = self.lock().iter().map(|p| p.status()).collect();
                let names: Vec<&str> = self.study.conditions.iter().map(|c| c.name()).collect();
                let body = serde_json::json!({
                    "page": "experimenter",
                    "title": self.study.title,
                    "conditions": names,
                    "participants": statuses,
                });
                http::json(request, 200, body.to_string());
            }
            (Method::Post, "/api/control") => {
                #[derive(Deserialize)]
                struct Control {
                    participant: String,
                    action: String,
                }
                let c = match read::<Control>(&mut request) {
                    Ok(c) => c,
                    Err((status, why)) => return http::text(request, status, &why),
                };
                let Some(p) = self
                    .lock()
                    .iter()
                    .find(|p| p.record.code == c.participant)
                    .cloned()
                else {
                    return refuse(
                        request,
                        404,
                        &format!("there is no participant {}", c.participant),
                    );
                };
                let done = match c.action.as_str() {
                    "pause" => p.pause(true),
                    "resume" => p.pause(false),
                    "end" => p.end(),
                    _ => {
                        return refuse(request, 422, "the actions are pause, resume and end");
                    }
                };
                session_answer(request, done);
            }
            _ => http::text(request, 404, "not found"),
        }
    }

    fn participant_routes(
        &self,
        p: &Arc<Participant>,
        mut request: Request,
        path: &str,
        query: &str,
        token: &str,
    ) {
        let hub = p
            .hub()
            .filter(|h| matches!(p.stage(), Stage::Teaching { .. }) && !h.interlude());
        match (request.method(), path) {
            (Method::Get, "/") => match hub {
                Some(hub) => http::route(&hub, request, path, query),
                None => Self::page(request, "participant", token),
            },
            (Method::Get, "/api/study") => {
                http::json(request, 200, self.participant_json(p).to_string());
            }
            (Method::Post, "/api/consent") => {
                match read_named::<serde_json::Value>(&mut request, p) {
                    Ok(_) => session_answer(request, p.consent()),
                    Err((status, why)) => refuse(request, status, &why),
                }
            }
            (Method::Post, "/api/questionnaire") => {
                #[derive(Deserialize)]
                struct Questionnaire {
                    #[serde(default)]
                    block: Option<usize>,
                    #[serde(default)]
                    episode: Option<usize>,
                    answers: serde_json::Map<String, serde_json::Value>,
                }
                match read_named::<Questionnaire>(&mut request, p) {
                    Ok(q) => {
                        let at = q.block.zip(q.episode);
                        session_answer(request, p.questionnaire(at, &q.answers));
                    }
                    Err((status, why)) => refuse(request, status, &why),
                }
            }
            (Method::Post, "/api/answer") if p.paused() => {
                refuse(request, 409, &SessionError::Paused.to_string());
            }
            _ => match p.hub() {
                Some(hub) => http::route(&hub, request, path, query),
                None => http::text(
                    request,
                    409,
                    "nothing is being taught now: load the page again",
                ),
            },
        }
    }

    fn participant_json(&self, p: &Participant) -> serde_json::Value {
        let status = p.status();
        let (condition, items) = match status.stage {
            Stage::Teaching { block, .. } | Stage::Episode { block, .. } => (
                p.record.blocks.get(block).cloned(),
                if matches!(status.stage, Stage::Episode { .. }) {
                    self.study.questionnaire.episode.clone()
                } else {
                    Vec::new()
                },
            ),
            Stage::End => (None, self.study.questionnaire.end.clone()),
            Stage::Consent | Stage::Done => (None, Vec::new()),
        };
        let episodes = condition
            .as_deref()
            .and_then(|c| self.study.condition(c))
            .map(|c| c.file.episodes);
        serde_json::json!({
            "page": "participant",
            "title": self.study.title,
            "texts": self.study.texts,
            "code": p.record.code,
            "blocks": p.record.blocks.len(),
            "condition": condition,
            "episodes": episodes,
            "status": status,
            "items": items,
        })
    }
}

/// Starts `p`'s study on a thread of its own.
fn spawn(p: &Arc<Participant>) {
    let runner = p.clone();
    std::thread::spawn(move || {
        // The error is kept in the participant's status for the experimenter.
        let _ = runner.run();
    });
}

/// A JSON body of type `T`, or the status and sentence to refuse it with.
fn read<T: serde::de::DeserializeOwned>(request: &mut Request) -> Result<T, (u16, String)> {
    let text = http::body_up_to(request, MAX_BODY).map_err(|(s, w)| (s, w.to_string()))?;
    serde_json::from_str(&text).map_err(|e| (400, format!("not a request of this page: {e}")))
}

/// A JSON body of type `T` that names participant `p` (`"participant"`): a request carrying
/// `p`'s token for another participant is refused.
fn read_named<T: serde::de::DeserializeOwned>(
    request: &mut Request,
    p: &Participant,
) -> Result<T, (u16, String)> {
    let value: serde_json::Value = read(request)?;
    let named = value.get("participant").and_then(|v| v.as_str());
    if named != Some(p.record.code.as_str()) {
        return Err((
            403,
            format!(
                "this request is for participant {}, but its token is another participant's: nothing was taken",
                named.unwrap_or("(none named)")
            ),
        ));
    }
    serde_json::from_value(value).map_err(|e| (400, format!("not a request of this page: {e}")))
}

fn refuse(request: Request, status: u16, why: &str) {
    let body = serde_json::json!({ "refused": why }).to_string();
    http::json(request, status, body);
}

fn session_answer(request: Request, done: Result<(), SessionError>) {
    match done {
        Ok(()) => http::json(request, 200, r#"{"taken":true}"#.into()),
        Err(e) => {
            let status = match e {
                SessionError::Answer(_) => 422,
                SessionError::NotAsked | SessionError::Paused => 409,
                SessionError::Over => 410,
                SessionError::Log(_) | SessionError::Human(_) | SessionError::Run { .. } => 500,
            };
            refuse(request, status, &e.to_string());
        }
    }
}
