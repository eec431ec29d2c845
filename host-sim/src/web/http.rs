//! The requests the server answers, and the checks every request passes first.

use super::hub::{Hub, Next};
use crate::teacher::web::{Answer, Input, Refused};
use serde::Deserialize;
use std::io::{Read, Write};
use std::net::{Ipv4Addr, Ipv6Addr};
use std::sync::mpsc;
use std::time::Duration;
use tiny_http::{Header, Method, Request, Response};

const INDEX: &str = include_str!("assets/index.html");
const CSS: &str = include_str!("assets/pendant.css");
const JS: &str = include_str!("assets/pendant.js");

/// The largest request body read (an answer is some 100 bytes).
const MAX_BODY: usize = 4096;

/// How often an idle live stream sends a comment line: a page that went away is noticed by
/// the failed write, and proxies keep the connection open.
const HEARTBEAT: Duration = Duration::from_secs(2);

/// The page's policy: its own scripts, styles and connections only; no frames, no forms.
const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; connect-src 'self'; \
                   img-src 'self' data:; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

/// Why a request is refused before it is read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Forbidden {
    /// No `Host` header, several, or one that names another server (DNS rebinding).
    Host,
    /// An `Origin` header of another site.
    Origin,
    /// A `Sec-Fetch-Site` header saying another site sent it.
    CrossSite,
    /// No token, or the wrong one.
    Token,
}

impl Forbidden {
    /// The sentence a refused request is answered with.
    pub fn message(self) -> &'static str {
        match self {
            Forbidden::Host => {
                "forbidden: this server answers only to the address it printed (Host header)"
            }
            Forbidden::Origin => "forbidden: a request from another site (Origin header)",
            Forbidden::CrossSite => "forbidden: a request from another site (Sec-Fetch-Site)",
            Forbidden::Token => "forbidden: open the URL that host-sim printed, with its token",
        }
    }
}

/// The checks of every request: the session's token, and a `Host` (and `Origin`) that is this
/// server's.
pub struct Guard {
    token: String,
    port: u16,
    name: Option<String>,
}

impl Guard {
    /// A guard for a server on `port`, with `token`; `name` is the host name it was asked to
    /// listen on, if that was a name and not an address (`localhost` is always accepted).
    pub fn new(token: String, port: u16, name: Option<String>) -> Self {
        Guard {
            token,
            port,
            name: name.map(|n| n.to_ascii_lowercase()),
        }
    }

    /// Whether a `Host` header names this server. An IP address (any: a browser sends the
    /// one it connected to) or `localhost` with this port, or the name it listens on; a
    /// DNS-rebinding page's requests carry its own name and are refused.
    pub fn host_allowed(&self, host: &str) -> bool {
        let (name, port, ip) = match host.strip_prefix('[') {
            Some(rest) => match rest.split_once(']') {
                Some((ip, "")) => (ip, None, ip.parse::<Ipv6Addr>().is_ok()),
                Some((ip, tail)) => match tail.strip_prefix(':') {
                    Some(port) => (ip, Some(port), ip.parse::<Ipv6Addr>().is_ok()),
                    None => return false,
                },
                None => return false,
            },
            None => {
                let (name, port) = match host.rsplit_once(':') {
                    Some((name, port)) => (name, Some(port)),
                    None => (host, None),
                };
                (name, port, name.parse::<Ipv4Addr>().is_ok())
            }
        };
        let port_ok = match port {
            None => self.port == 80,
            Some(p) => p.parse::<u16>() == Ok(self.port),
        };
        let name = name.to_ascii_lowercase();
        port_ok && (ip || name == "localhost" || self.name.as_deref() == Some(name.as_str()))
    }

    /// Checks `request`, whose query string is `query`: [`Guard::check_site`], then the
    /// token.
    pub fn check(&self, request: &Request, query: &str) -> Result<(), Forbidden> {
        self.check_site(request)?;
        let token = query_value(query, "token").unwrap_or("");
        if !same_bytes(token.as_bytes(), self.token.as_bytes()) {
            return Err(Forbidden::Token);
        }
        Ok(())
    }

    /// Checks that `request` is addressed to this server (`Host`) and comes from no other
    /// site (`Origin`, `Sec-Fetch-Site`); the token is not looked at (a server with several
    /// tokens, such as a study's, checks its own).
    pub fn check_site(&self, request: &Request) -> Result<(), Forbidden> {
        let headers = |name: &'static str| {
            request
                .headers()
                .iter()
                .filter(move |h| h.field.equiv(name))
                .map(|h| h.value.as_str())
        };
        let mut hosts = headers("Host");
        let (Some(host), None) = (hosts.next(), hosts.next()) else {
            return Err(Forbidden::Host);
        };
        if !self.host_allowed(host) {
            return Err(Forbidden::Host);
        }
        for origin in headers("Origin") {
            if !origin.eq_ignore_ascii_case(&format!("http://{host}")) {
                return Err(Forbidden::Origin);
            }
        }
        for site in headers("Sec-Fetch-Site") {
            if !matches!(site, "same-origin" | "none") {
                return Err(Forbidden::CrossSite);
            }
        }
        Ok(())
    }
}

/// Compares in time independent of where the bytes differ, so that the token cannot be
/// found a byte at a time by timing.
pub fn same_bytes(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The value of `key` in a query string (no percent-decoding: every value this server reads
/// is hex or a plain name).
pub fn query_value<'a>(query: &'a str, key: &str) -> Option<&'a str> {
    query
        .split('&')
        .filter_map(|kv| kv.split_once('='))
        .find(|(k, _)| *k == key)
        .map(|(_, v)| v)
}

/// A page's id: what it sends as `client` (it draws 16 random bytes, in hex).
fn client_ok(client: &str) -> bool {
    (1..=64).contains(&client.len())
        && client
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

fn header(name: &str, value: &str) -> Option<Header> {
    Header::from_bytes(name.as_bytes(), value.as_bytes()).ok()
}

/// Answers `request` with `status` and `body` of `content_type`, with the headers every
/// answer of this server carries (no caching, no sniffing, no framing; the page's policy on
/// HTML).
pub fn respond(request: Request, status: u16, content_type: &str, body: impl Into<Vec<u8>>) {
    let mut response = Response::from_data(body.into()).with_status_code(status);
    let mut headers = vec![
        header("Content-Type", content_type),
        header("Cache-Control", "no-store"),
        header("X-Content-Type-Options", "nosniff"),
        header("Referrer-Policy", "no-referrer"),
        header("X-Frame-Options", "DENY"),
    ];
    if content_type.starts_with("text/html") {
        headers.push(header("Content-Security-Policy", CSP));
    }
    for h in headers.into_iter().flatten() {
        response.add_header(h);
    }
    // A page that went away needs no answer.
    let _ = request.respond(response);
}

/// Answers `request` with `status` and a line of plain text.
pub fn text(request: Request, status: u16, body: &str) {
    respond(request, status, "text/plain; charset=utf-8", body);
}

/// Answers `request` with `status` and a JSON body.
pub fn json(request: Request, status: u16, body: String) {
    respond(request, status, "application/json", body);
}

fn refused(request: Request, why: &Refused) {
    let status = match why {
        Refused::ReadOnly | Refused::NotAsking | Refused::Stale => 409,
        Refused::Over => 410,
        Refused::NotNextToRobot { .. }
        | Refused::NoSuchCell { .. }
        | Refused::Score { .. }
        | Refused::NotOffered { .. } => 422,
    };
    let body = serde_json::json!({ "refused": why.to_string() }).to_string();
    json(request, status, body);
}

/// Answers `request`: the checks, then the route.
pub fn handle(hub: &Hub, guard: &Guard, request: Request) {
    let url = request.url().to_string();
    let (path, query) = url.split_once('?').unwrap_or((url.as_str(), ""));
    if let Err(why) = guard.check(&request, query) {
        return text(request, 403, why.message());
    }
    route(hub, request, path, query);
}

/// Answers `request` for `path` (with `query`) from `hub`, once it has passed the checks:
/// the pendant's routes (see [`crate::web`]), `404` for any other path.
pub fn route(hub: &Hub, request: Request, path: &str, query: &str) {
    let client = query_value(query, "client");
    match (request.method(), path) {
        (Method::Get, "/") => {
            let token = query_value(query, "token").unwrap_or("");
            respond(
                request,
                200,
                "text/html; charset=utf-8",
                INDEX.replace("{{TOKEN}}", token),
            );
        }
        (Method::Get, "/pendant.css") => respond(request, 200, "text/css; charset=utf-8", CSS),
        (Method::Get, "/pendant.js") => {
            respond(request, 200, "text/javascript; charset=utf-8", JS);
        }
        (Method::Get, "/api/state") => {
            let body = hub.envelope(client.unwrap_or(""));
            json(request, 200, body);
        }
        (Method::Get, "/api/events") => match (client, query_value(query, "load")) {
            (Some(c), Some(l)) if client_ok(c) && client_ok(l) => {
                let (c, l) = (c.to_string(), l.to_string());
                events(hub, request, &c, &l);
            }
            _ => text(
                request,
                400,
                "a live stream needs the page's client and load ids",
            ),
        },
        (Method::Post, "/api/answer") => answer(hub, request),
        (Method::Post, "/api/take") => take(hub, request, false),
        (Method::Post, "/api/leave") => take(hub, request, true),
        (_, "/" | "/pendant.css" | "/pendant.js" | "/api/state" | "/api/events") => {
            text(request, 405, "method not allowed")
        }
        (_, "/api/answer" | "/api/take" | "/api/leave") => text(request, 405, "method not allowed"),
        _ => text(request, 404, "not found"),
    }
}

/// The body of a POST: JSON, at most 4096 bytes; or the status and sentence to
/// refuse it with.
pub fn body(request: &mut Request) -> Result<String, (u16, &'static str)> {
    body_up_to(request, MAX_BODY)
}

/// The body of a POST: JSON, at most `max` bytes; or the status and sentence to refuse it
/// with.
pub fn body_up_to(request: &mut Request, max: usize) -> Result<String, (u16, &'static str)> {
    let is_json = request
        .headers()
        .iter()
        .any(|h| h.field.equiv("Content-Type") && h.value.as_str().starts_with("application/json"));
    if !is_json {
        return Err((415, "send application/json"));
    }
    if request.body_length().is_some_and(|n| n > max) {
        return Err((413, "too large"));
    }
    let mut text = String::new();
    request
        .as_reader()
        .take(max as u64 + 1)
        .read_to_string(&mut text)
        .map_err(|_| (400, "unreadable body"))?;
    if text.len() > max {
        return Err((413, "too large"));
    }
    Ok(text)
}

#[derive(Deserialize)]
struct AnswerBody {
    client: String,
    question: u64,
    input: Input,
}

#[derive(Deserialize)]
struct TakeBody {
    client: String,
    #[serde(default)]
    load: String,
}

fn answer(hub: &Hub, mut request: Request) {
    let parsed = body(&mut request)
        .and_then(|b| serde_json::from_str::<AnswerBody>(&b).map_err(|_| (400, "not an answer")));
    let a = match parsed {
        Ok(a) => a,
        Err((status, why)) => return text(request, status, why),
    };
    if let Err(why) = hub.check_answer(&a.client, a.question) {
        return refused(request, &why);
    }
    let Some(answers) = hub.answers() else {
        return refused(request, &Refused::Over);
    };
    let (verdict, wait) = mpsc::channel();
    let sent = answers.send(Answer {
        question: a.question,
        input: a.input,
        verdict,
    });
    // No teacher to receive it, or one that went away without a verdict: the run is over.
    match sent.ok().and_then(|()| wait.recv().ok()) {
        Some(Ok(())) => json(request, 200, r#"{"taken":true}"#.into()),
        Some(Err(why)) => refused(request, &why),
        None => refused(request, &Refused::Over),
    }
}

/// `POST /api/take` (`leave` false) or `/api/leave`.
fn take(hub: &Hub, mut request: Request, leave: bool) {
    let parsed = body(&mut request)
        .and_then(|b| serde_json::from_str::<TakeBody>(&b).map_err(|_| (400, "not a client")));
    match parsed {
        Ok(t) if client_ok(&t.client) => {
            if leave {
                hub.leave(&t.client, &t.load);
            } else {
                hub.take_over(&t.client);
            }
            json(request, 200, r#"{"done":true}"#.into());
        }
        Ok(_) => text(request, 400, "not a client id"),
        Err((status, why)) => text(request, status, why),
    }
}

/// The live channel: server-sent events, one `data:` line with the state as `client` sees
/// it after every change, a comment line when idle.
fn events(hub: &Hub, request: Request, client: &str, load: &str) {
    let mut w = request.into_writer();
    let head = "HTTP/1.1 200 OK\r\n\
                Content-Type: text/event-stream; charset=utf-8\r\n\
                Cache-Control: no-store\r\n\
                X-Content-Type-Options: nosniff\r\n\
                Connection: close\r\n\r\n\
                retry: 1000\n\n";
    if w.write_all(head.as_bytes())
        .and_then(|()| w.flush())
        .is_err()
    {
        return;
    }
    let id = hub.open_stream(client, load);
    loop {
        let (message, rev) = match hub.next_for(id, HEARTBEAT) {
            Next::Send(rev, state) => (format!("data: {state}\n\n"), Some(rev)),
            Next::Idle => (":\n\n".to_string(), None),
            Next::Closed => break,
        };
        if w.write_all(message.as_bytes())
            .and_then(|()| w.flush())
            .is_err()
        {
            break;
        }
        if let Some(rev) = rev {
            hub.sent(id, rev);
        }
    }
    hub.close_stream(id);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_this_servers_hosts_are_answered() {
        let g = Guard::new("t".into(), 8080, Some("Pendant.Lab".into()));
        for ok in [
            "127.0.0.1:8080",
            "localhost:8080",
            "LOCALHOST:8080",
            "[::1]:8080",
            "192.168.1.20:8080",
            "pendant.lab:8080",
        ] {
            assert!(g.host_allowed(ok), "{ok}");
        }
        for bad in [
            "evil.example:8080",
            "127.0.0.1:8081",
            "127.0.0.1",
            "localhost",
            "[::1]",
            "[evil]:8080",
            "localhost.evil.example:8080",
            "127.0.0.1:8080:8080",
            "",
            ":8080",
        ] {
            assert!(!g.host_allowed(bad), "{bad}");
        }
        let on_80 = Guard::new("t".into(), 80, None);
        assert!(on_80.host_allowed("127.0.0.1"));
        assert!(on_80.host_allowed("[::1]"));
        assert!(!on_80.host_allowed("pendant.lab"));
    }

    #[test]
    fn queries_and_ids() {
        assert_eq!(query_value("token=ab&client=c1", "client"), Some("c1"));
        assert_eq!(query_value("token=ab&client=c1", "token"), Some("ab"));
        assert_eq!(query_value("tokenx=ab", "token"), None);
        assert!(same_bytes(b"abc", b"abc"));
        assert!(!same_bytes(b"abc", b"abd"));
        assert!(!same_bytes(b"abc", b"abcd"));
        assert!(client_ok("0f3a-b_9"));
        assert!(!client_ok(""));
        assert!(!client_ok("a b"));
        assert!(!client_ok(&"a".repeat(65)));
    }
}
