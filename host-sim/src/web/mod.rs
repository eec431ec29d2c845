//! The teaching pendant in a browser (`--teacher web`): a small HTTP server that shows the run
//! on a page and carries the person's answers to the [`WebTeacher`].
//!
//! # Who does what
//!
//! ```text
//! run thread (the CLI's)      run::run_observed(opts, agent, WebTeacher, Screen)
//!   Screen (run::Observe)       after every step and episode: weights, greedy policy,
//!                               values, counters, metrics -> the Hub
//!   WebTeacher (teacher::Teach) puts its Question on the Hub (HubBoard), blocks on its
//!                               channel until an Answer to it is taken
//! accept thread               tiny_http's incoming requests, one thread per request
//! request threads             the checks (Guard), then: the page and its two assets, the
//!                               state, the live stream, answers (sent to the teacher's
//!                               channel; the request waits for the verdict), take-over
//! stream threads              one per open page: the newest state after every change
//! ```
//!
//! The teaching rules (what a click means, what is refused and why, "end the episode") are
//! [`crate::teacher::web`]'s; the hub only holds what the run showed it. The server holds the
//! state, so a reloaded page resumes where it was, and a page that is closed loses nothing
//! (the log is written as each answer is taken; a robot across a link keeps its snapshots).
//!
//! # Routes
//!
//! Every request needs `?token=TOKEN` (the one in the printed URL; 128 random bits), a `Host`
//! header naming this server (an IP address or `localhost` with its port, or the name it was
//! told to listen on), and no `Origin` or `Sec-Fetch-Site` of another site; anything else is
//! `403` and changes nothing. Nothing but these is served (`404`):
//!
//! | route | what |
//! | --- | --- |
//! | `GET /` | the page (HTML, CSS and JavaScript are embedded in the binary) |
//! | `GET /pendant.css`, `GET /pendant.js` | its style and script |
//! | `GET /api/state?client=ID` | `{"role": "teacher" or "viewer", "teaching": whether any page teaches, "state": {...}}` ([`hub::Page`]) |
//! | `GET /api/events?client=ID&load=ID` | server-sent events: the same object after every change |
//! | `POST /api/answer` | `{"client", "question", "input"}` ([`crate::teacher::web::Input`]): `200 {"taken": true}`, or `409`/`410`/`422 {"refused": reason}` |
//! | `POST /api/take` | `{"client"}`: this page teaches from now on, the others watch |
//! | `POST /api/leave` | `{"client", "load"}`: this load of the page is closing or reloading (its stream is forgotten) |
//!
//! A page draws its client id once per tab (it survives a reload) and a load id per load.
//! The first page to open its live stream teaches; a page opened while another teaches
//! watches (read-only) until it takes over. When the teaching page goes away (it says so on
//! leaving, or its stream's next write fails) nobody teaches: the next page to open teaches,
//! and the watching ones say so and offer to take over. A reloaded page keeps its client
//! id, and so its role.

pub mod http;
pub mod hub;

use crate::run::{Outcome, RunOptions};
use crate::teacher::human::Log;
use crate::teacher::web::WebTeacher;
use http::Guard;
use hub::{End, Hub, HubBoard, Screen};
use std::fmt::Write as _;
use std::io;
use std::net::{IpAddr, SocketAddr, TcpListener, ToSocketAddrs};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, mpsc};

/// The address served when none is given: loopback only.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:8080";

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum WebError {
    /// The world declares features of its own; the page draws colour worlds only.
    #[error("the web page draws colour worlds only, not a world of declared features")]
    DeclaredWorld,
    /// The address does not resolve.
    #[error("cannot listen on {listen:?}: not HOST:PORT")]
    Address {
        /// The address as given.
        listen: String,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// Nothing could be bound.
    #[error("cannot listen on {listen}")]
    Bind {
        /// The address as given.
        listen: String,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// The HTTP server could not start on the bound socket.
    #[error("cannot start the web server: {0}")]
    Server(String),
    /// No random token could be drawn.
    #[error("cannot draw the session's random token: {0}")]
    Token(getrandom::Error),
}

/// A running web pendant.
pub struct Web {
    hub: Arc<Hub>,
    addr: SocketAddr,
    url: String,
}

/// The host part of `HOST:PORT` (`[v6]:PORT` without its brackets).
fn host_part(listen: &str) -> &str {
    let host = listen.rsplit_once(':').map_or(listen, |(h, _)| h);
    host.trim_start_matches('[').trim_end_matches(']')
}

/// A server bound to its address, not yet serving.
pub struct Bound {
    /// The HTTP server on the bound socket.
    pub server: tiny_http::Server,
    /// The address it listens on.
    pub addr: SocketAddr,
    /// The host name it was asked to listen on, if that was a name and not an address (for
    /// [`Guard::new`]).
    pub name: Option<String>,
    /// `http://HOST:PORT`, to open on this machine (an unspecified address as loopback).
    pub base: String,
}

/// Binds `listen` (`HOST:PORT`; port 0 picks a free one).
pub fn bind(listen: &str) -> Result<Bound, WebError> {
    let addrs: Vec<SocketAddr> = listen
        .to_socket_addrs()
        .map_err(|source| WebError::Address {
            listen: listen.to_string(),
            source,
        })?
        .collect();
    let listener = TcpListener::bind(&addrs[..]).map_err(|source| WebError::Bind {
        listen: listen.to_string(),
        source,
    })?;
    let addr = listener.local_addr().map_err(|source| WebError::Bind {
        listen: listen.to_string(),
        source,
    })?;
    let server = tiny_http::Server::from_listener(listener, None)
        .map_err(|e| WebError::Server(e.to_string()))?;
    let host = host_part(listen);
    let name = host.parse::<IpAddr>().is_err().then(|| host.to_string());
    let url_host = match addr.ip() {
        ip if ip.is_unspecified() && ip.is_ipv4() => "127.0.0.1".to_string(),
        ip if ip.is_unspecified() => "[::1]".to_string(),
        _ if name.is_some() => host.to_string(),
        IpAddr::V4(ip) => ip.to_string(),
        IpAddr::V6(ip) => format!("[{ip}]"),
    };
    let base = format!("http://{url_host}:{}", addr.port());
    Ok(Bound {
        server,
        addr,
        name,
        base,
    })
}

/// A fresh token: 128 random bits in hex.
pub fn random_token() -> Result<String, WebError> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes).map_err(WebError::Token)?;
    Ok(bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    }))
}

impl Web {
    /// Serves the run of `opts` on `listen` (`HOST:PORT`; port 0 picks a free one), showing
    /// `log` as where the session is written.
    pub fn start(listen: &str, opts: &RunOptions, log: Option<&Path>) -> Result<Web, WebError> {
        // The page draws colours: a world of declared features has no colours to draw.
        if !opts.grid.features().is_colours() {
            return Err(WebError::DeclaredWorld);
        }
        let Bound {
            server,
            addr,
            name,
            base,
        } = bind(listen)?;
        let token = random_token()?;
        let url = format!("{base}/?token={token}");
        let guard = Arc::new(Guard::new(token, addr.port(), name));
        let hub = Arc::new(Hub::new(opts, log.map(|p| p.display().to_string())));
        let served = hub.clone();
        std::thread::spawn(move || {
            for request in server.incoming_requests() {
                let (hub, guard) = (served.clone(), guard.clone());
                std::thread::spawn(move || http::handle(&hub, &guard, request));
            }
        });
        Ok(Web { hub, addr, url })
    }

    /// The URL to open on this machine, with the token.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Whether only this machine can reach it.
    pub fn is_loopback(&self) -> bool {
        self.addr.ip().is_loopback()
    }

    /// The teacher that the page answers, writing `log`.
    pub fn teacher(&self, log: Option<Log>) -> WebTeacher {
        let (tx, rx) = mpsc::channel();
        self.hub.set_answers(tx);
        WebTeacher::new(Box::new(HubBoard(self.hub.clone())), rx, log)
    }

    /// The run continues a learner that held `first_episode` episodes (a robot across a
    /// link, known once it has said what it holds).
    pub fn continues(&self, first_episode: usize) {
        self.hub.set_first_episode(first_episode);
    }

    /// The run's observer that keeps the page's picture of the learner.
    pub fn screen(&self) -> Screen {
        Screen(self.hub.clone())
    }

    /// The run ended with `outcome` (or stopped with the error): the pages are told (an error
    /// as its sentence and its causes), and this returns once they have been sent it (a few
    /// seconds at most).
    pub fn finish(&self, outcome: Result<&Outcome, &(dyn std::error::Error + 'static)>) {
        self.hub.finish(end_of(outcome));
    }
}

/// How a run that ended with `outcome` (or stopped with the error) ended, as the page says it
/// (an error as its sentence and its causes).
pub fn end_of(outcome: Result<&Outcome, &(dyn std::error::Error + 'static)>) -> End {
    match outcome {
        Ok(o) => End {
            quit: o.quit,
            episodes: o.episodes.len(),
            error: None,
        },
        Err(e) => End {
            quit: false,
            episodes: 0,
            error: Some(with_causes(e)),
        },
    }
}

/// `e` and its causes, each after a colon (as `anyhow` writes an error with `{:#}`).
fn with_causes(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

/// Starts the system's browser on `url`, if there is one (`xdg-open`, `open` on macOS,
/// `start` on Windows). The child exits on its own; its status says whether a browser took
/// the URL.
pub fn open_browser(url: &str) -> io::Result<Child> {
    let mut command = if cfg!(target_os = "macos") {
        Command::new("open")
    } else if cfg!(windows) {
        let mut c = Command::new("cmd");
        c.args(["/C", "start", ""]);
        c
    } else {
        Command::new("xdg-open")
    };
    command
        .arg(url)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
}

#[cfg(test)]
mod tests {
    /// An error that stopped the run reaches the page with its causes, as the terminal shows
    /// it.
    #[test]
    fn an_error_is_written_with_its_causes() {
        #[derive(Debug, thiserror::Error)]
        #[error("episode 3, step 7")]
        struct Outer(#[source] std::io::Error);
        let e = Outer(std::io::Error::other("the link broke"));
        assert_eq!(super::with_causes(&e), "episode 3, step 7: the link broke");
        assert_eq!(super::with_causes(&std::io::Error::other("alone")), "alone");
    }
}
