//! Simulated participants: one of the simulated teachers taking part in a served study over
//! HTTP, as a person's browser does (the same requests the pages send), thinking a set time
//! before each answer. For the browser-free tests and for measuring a study server under
//! several participants at once (docs/study.md).
//!
//! A simulated participant joins with its code on the start page's token (or uses the link
//! it was given), agrees to the consent, teaches every question of every block with its
//! teacher (its feedback as the page's input: an instruction, a score clamped to the page's
//! `-2..=2`, or no feedback; a kind the condition does not offer is given as no feedback),
//! answers every Likert item with the scale's point nearest to the learner's goal success
//! (0 the lowest point, 1 the highest) and every free-text item with "simulated", and stops
//! when its session is done, or after a given number of answers.

use crate::HostGrid;
use crate::teacher::web::Input;
use crate::teacher::{ActionName, Feedback, Reply, Teach, TeacherSpec, View};
use serde_json::{Value, json};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tutelage_core::{Stream, stream_rng};

/// Why a simulated participant stopped before its session was done.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The server could not be reached, or answered something that is not HTTP.
    #[error("no answer from the study server at port {port}")]
    Unreachable {
        /// The port.
        port: u16,
    },
    /// The server refused a request the simulated participant had to make.
    #[error("{what}: the server answered {status}: {body}")]
    Refused {
        /// The request.
        what: String,
        /// The status.
        status: u16,
        /// The body.
        body: String,
    },
    /// The server's answer is not what the pages expect.
    #[error("{what}: not the study server's answer: {body}")]
    Unexpected {
        /// The request.
        what: String,
        /// The body.
        body: String,
    },
    /// The simulated teacher cannot teach this world.
    #[error("the simulated teacher: {0}")]
    Teacher(String),
    /// Nothing changed for longer than the patience given.
    #[error("the session did not move on for {0:?}")]
    Stuck(Duration),
}

/// What a simulated participant did.
#[derive(Clone, Debug, Default)]
pub struct SimOutcome {
    /// The participant's code.
    pub code: String,
    /// The token of its link.
    pub token: String,
    /// Teaching answers taken.
    pub answers: usize,
    /// Each taken answer's round trip: from sending it to the server's "taken".
    pub round_trips: Vec<Duration>,
    /// From an answer taken to the next question seen on the page, within an episode (the
    /// robot's learning and moving, and up to 10 ms of polling).
    pub next_question: Vec<Duration>,
    /// Questionnaires answered.
    pub questionnaires: usize,
    /// Whether its session is done (false: it stopped after the answers it was given).
    pub done: bool,
}

/// A simulated participant.
#[derive(Clone, Debug)]
pub struct Simulated {
    /// Its code.
    pub code: String,
    /// Its teacher (one that needs no policy: not the policy-advantage ones).
    pub teacher: TeacherSpec,
    /// Its think time before each answer (teaching and questionnaires).
    pub think: Duration,
    /// Stop after this many teaching answers (`None`: teach to the end).
    pub stop_after: Option<usize>,
    /// Stop at the first questionnaire, without answering it.
    pub stop_at_questionnaire: bool,
    /// The seed of its teacher's random choices.
    pub seed: u64,
    /// How long nothing may change before it gives up.
    pub patience: Duration,
}

/// The HTTP side: one request per connection, to `host:port`.
struct Http {
    host: String,
    port: u16,
}

impl Http {
    fn request(
        &self,
        method: &str,
        target: &str,
        body: Option<&Value>,
    ) -> Result<(u16, String), SimError> {
        request(&self.host, self.port, method, target, body)
    }
}

/// One HTTP/1.1 request to `host:port` as the study's pages send it (`Host` of that address,
/// a JSON `body` if any, the connection closed after): the status and the body (de-chunked).
pub fn request(
    host: &str,
    port: u16,
    method: &str,
    target: &str,
    body: Option<&Value>,
) -> Result<(u16, String), SimError> {
    let unreachable = || SimError::Unreachable { port };
    let mut s = TcpStream::connect((host, port)).map_err(|_| unreachable())?;
    s.set_read_timeout(Some(Duration::from_secs(120)))
        .map_err(|_| unreachable())?;
    let body = body.map(Value::to_string).unwrap_or_default();
    let req = format!(
        "{method} {target} HTTP/1.1\r\nHost: {host}:{port}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    );
    s.write_all(req.as_bytes()).map_err(|_| unreachable())?;
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).map_err(|_| unreachable())?;
    let text = String::from_utf8_lossy(&raw).into_owned();
    let (head, rest) = text.split_once("\r\n\r\n").ok_or_else(unreachable)?;
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .ok_or_else(unreachable)?;
    let chunked = head
        .lines()
        .any(|l| l.eq_ignore_ascii_case("transfer-encoding: chunked"));
    Ok((status, if chunked { dechunk(rest) } else { rest.into() }))
}

fn dechunk(mut rest: &str) -> String {
    let mut out = String::new();
    while let Some((size, tail)) = rest.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 || tail.len() < n {
            break;
        }
        out.push_str(&tail[..n]);
        rest = tail[n..].trim_start_matches("\r\n");
    }
    out
}

/// `http://HOST:PORT/?token=T` as (host, port, token).
pub fn parse_url(url: &str) -> Option<(String, u16, String)> {
    let rest = url.strip_prefix("http://")?;
    let (authority, tail) = rest.split_once('/')?;
    let (host, port) = authority.rsplit_once(':')?;
    let token = tail.split("token=").nth(1)?.split('&').next()?;
    Some((
        host.trim_start_matches('[')
            .trim_end_matches(']')
            .to_string(),
        port.parse().ok()?,
        token.to_string(),
    ))
}

fn json_of(what: &str, (status, body): (u16, String)) -> Result<Value, SimError> {
    if status != 200 {
        return Err(SimError::Refused {
            what: what.into(),
            status,
            body,
        });
    }
    serde_json::from_str(&body).map_err(|_| SimError::Unexpected {
        what: what.into(),
        body,
    })
}

/// The page's input for a simulated teacher's feedback.
fn input_of(feedback: Feedback) -> Input {
    match feedback {
        Feedback::Instruction { action } => Input::Instruct { action },
        Feedback::Score { value } => Input::Score {
            value: value.clamp(-2.0, 2.0),
        },
        Feedback::None => Input::Nothing,
    }
}

/// The world of a pendant page's state, as a grid.
fn grid_of(world: &Value) -> Option<HostGrid> {
    let cols = world["cols"].as_u64()? as usize;
    let cells: Vec<u64> = world["cells"]
        .as_array()?
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    let text: String = cells
        .chunks(cols.max(1))
        .map(|row| row.iter().map(|c| c.to_string()).collect::<String>() + "\n")
        .collect();
    HostGrid::parse(&text).ok()
}

/// Joins the study served at `start_url` (the start page's link) as `sim`, and takes part.
pub fn join_and_take_part(start_url: &str, sim: &Simulated) -> Result<SimOutcome, SimError> {
    let bad = || SimError::Unexpected {
        what: "the start page's link".into(),
        body: start_url.into(),
    };
    let (host, port, token) = parse_url(start_url).ok_or_else(bad)?;
    let http = Http {
        host: host.clone(),
        port,
    };
    let v = json_of(
        "join",
        http.request(
            "POST",
            &format!("/api/join?token={token}"),
            Some(&json!({ "code": sim.code })),
        )?,
    )?;
    let mine = v["token"].as_str().ok_or_else(bad)?;
    take_part(&format!("http://{host}:{port}/?token={mine}"), sim)
}

/// Takes part as `sim` through the participant's link `url` (a new participant, or one
/// resuming: it goes on wherever the session is).
pub fn take_part(url: &str, sim: &Simulated) -> Result<SimOutcome, SimError> {
    let (host, port, token) = parse_url(url).ok_or_else(|| SimError::Unexpected {
        what: "the participant's link".into(),
        body: url.into(),
    })?;
    let http = Http { host, port };
    let client = format!("sim-{}", sim.code);
    let mut out = SimOutcome {
        code: sim.code.clone(),
        token: token.clone(),
        ..SimOutcome::default()
    };
    let mut teacher: Option<(HostGrid, Box<dyn Teach + Send>)> = None;
    let mut rng = stream_rng(sim.seed, Stream::World);
    let policy: Box<tutelage_core::Planner<f32, { crate::CELLS }>> = Box::default();
    let mut taken_at = Instant::now();
    let mut last_goal = 0.0f64;
    let mut taken_hub: Option<String> = None;
    // The answer last taken: its question's id, episode and when.
    let mut last_taken: Option<(u64, u64, Instant)> = None;
    loop {
        if sim.stop_after.is_some_and(|n| out.answers >= n) {
            return Ok(out);
        }
        if taken_at.elapsed() > sim.patience {
            return Err(SimError::Stuck(sim.patience));
        }
        let study = json_of(
            "the study's state",
            http.request("GET", &format!("/api/study?token={token}"), None)?,
        )?;
        let stage = study["status"]["stage"].clone();
        match stage["stage"].as_str() {
            Some("consent") => {
                std::thread::sleep(sim.think);
                json_of(
                    "consent",
                    http.request(
                        "POST",
                        &format!("/api/consent?token={token}"),
                        Some(&json!({ "participant": sim.code })),
                    )?,
                )?;
                taken_at = Instant::now();
            }
            Some("episode" | "end") if sim.stop_at_questionnaire => return Ok(out),
            Some(kind @ ("episode" | "end")) => {
                // How well the robot does now: the pendant's last episode record.
                let env = http.request(
                    "GET",
                    &format!("/api/state?token={token}&client={client}"),
                    None,
                )?;
                if let Ok(env) = serde_json::from_str::<Value>(&env.1)
                    && let Some(rec) = env["state"]["history"].as_array().and_then(|h| h.last())
                {
                    last_goal = rec["goal_success"].as_f64().unwrap_or(last_goal);
                }
                std::thread::sleep(sim.think);
                let mut answers = serde_json::Map::new();
                for item in study["items"].as_array().into_iter().flatten() {
                    let id = item["id"].as_str().unwrap_or_default().to_string();
                    let value = if item["kind"] == "likert" {
                        let (min, max) = (
                            item["min"].as_i64().unwrap_or(1),
                            item["max"].as_i64().unwrap_or(7),
                        );
                        json!(min + ((max - min) as f64 * last_goal).round() as i64)
                    } else {
                        json!("simulated")
                    };
                    answers.insert(id, value);
                }
                let mut body = json!({ "participant": sim.code, "answers": answers });
                if kind == "episode" {
                    body["block"] = stage["block"].clone();
                    body["episode"] = stage["episode"].clone();
                }
                let r = http.request(
                    "POST",
                    &format!("/api/questionnaire?token={token}"),
                    Some(&body),
                )?;
                // A questionnaire withdrawn meanwhile (ended, paused) is asked again or over.
                if r.0 == 200 {
                    out.questionnaires += 1;
                    taken_at = Instant::now();
                }
            }
            Some("done") => {
                out.done = true;
                return Ok(out);
            }
            _ => {
                // Teaching: the pendant's state.
                let env = http.request(
                    "GET",
                    &format!("/api/state?token={token}&client={client}"),
                    None,
                )?;
                if env.0 != 200 {
                    std::thread::sleep(Duration::from_millis(20));
                    continue;
                }
                let Ok(env) = serde_json::from_str::<Value>(&env.1) else {
                    continue;
                };
                let state = &env["state"];
                // A new block's page: this client teaches it.
                let hub_id = state["run"]["log"].as_str().map(str::to_string);
                if env["role"] != "teacher" || taken_hub != hub_id {
                    http.request(
                        "POST",
                        &format!("/api/take?token={token}"),
                        Some(&json!({ "client": client })),
                    )?;
                    taken_hub = hub_id;
                    teacher = None;
                    continue;
                }
                if let Some(rec) = state["history"].as_array().and_then(|h| h.last()) {
                    last_goal = rec["goal_success"].as_f64().unwrap_or(0.0);
                }
                let (Some(q), "asking") = (
                    state["question"].as_object(),
                    state["phase"].as_str().unwrap_or(""),
                ) else {
                    std::thread::sleep(Duration::from_millis(10));
                    continue;
                };
                let id = q["id"].as_u64().unwrap_or(0);
                if let Some((prev, episode, at)) = last_taken.take() {
                    if id != prev && q["episode"].as_u64() == Some(episode) {
                        out.next_question.push(at.elapsed());
                    } else if id == prev {
                        last_taken = Some((prev, episode, at));
                    }
                }
                if teacher.is_none() {
                    let grid = grid_of(&state["world"]).ok_or_else(|| SimError::Unexpected {
                        what: "the world".into(),
                        body: state["world"].to_string(),
                    })?;
                    let t = crate::teacher::simulated(&grid, sim.teacher.clone(), 0.0, false)
                        .map_err(|e| SimError::Teacher(e.to_string()))?;
                    teacher = Some((grid, t));
                }
                let Some((grid, t)) = teacher.as_mut() else {
                    continue;
                };
                let announced: ActionName = serde_json::from_value(q["announced"].clone())
                    .map_err(|_| SimError::Unexpected {
                        what: "the question".into(),
                        body: state["question"].to_string(),
                    })?;
                let view = View {
                    grid,
                    state: q["state"].as_u64().unwrap_or(0) as usize,
                    announced: announced.0,
                    policy: &policy,
                    episode: q["episode"].as_u64().unwrap_or(0) as usize,
                    step: q["step"].as_u64().unwrap_or(0) as usize,
                };
                let input = match t.reply(&view, &mut rng) {
                    Ok(Reply::Give(f)) => input_of(f),
                    Ok(Reply::Quit) => Input::Quit,
                    Err(e) => return Err(SimError::Teacher(e.to_string())),
                };
                std::thread::sleep(sim.think);
                let mut body = json!({ "client": client, "question": q["id"], "input": input });
                let sent = Instant::now();
                let mut r =
                    http.request("POST", &format!("/api/answer?token={token}"), Some(&body))?;
                if r.0 == 422 && r.1.contains("takes no") {
                    body["input"] = json!(Input::Nothing);
                    r = http.request("POST", &format!("/api/answer?token={token}"), Some(&body))?;
                }
                if r.0 == 200 {
                    out.round_trips.push(sent.elapsed());
                    out.answers += 1;
                    taken_at = Instant::now();
                    last_taken = Some((id, view.episode as u64, taken_at));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_and_inputs() {
        assert_eq!(
            parse_url("http://127.0.0.1:8080/?token=ab12"),
            Some(("127.0.0.1".into(), 8080, "ab12".into()))
        );
        assert_eq!(parse_url("ftp://x"), None);
        assert_eq!(input_of(Feedback::score(7.0)), Input::Score { value: 2.0 });
        assert_eq!(input_of(Feedback::None), Input::Nothing);
        let grid = grid_of(&json!({"rows": 1, "cols": 2, "cells": [0, 4]})).unwrap();
        assert_eq!((grid.rows(), grid.cols()), (1, 2));
    }
}
