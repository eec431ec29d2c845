//! A `host-sim study` server process for the tests (tests/study.rs, tests/study_browser.rs),
//! and plain HTTP requests to it.
#![allow(dead_code)]

use super::common::BIN;
use serde_json::{Value, json};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// A `host-sim study` server; killed (SIGKILL) on drop.
pub struct Server {
    child: Child,
    /// The port it listens on.
    pub port: u16,
    /// The start page's URL.
    pub start: String,
    /// The experimenter page's URL.
    pub experimenter: String,
    /// What it printed before serving.
    pub said: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Server {
    /// Serves `config` into `out` on any free port and waits for the URLs it prints.
    pub fn start(config: &Path, out: &Path) -> Server {
        Server::start_on(config, out, "127.0.0.1:0")
    }

    /// Serves `config` into `out` on `listen` and waits for the URLs it prints.
    pub fn start_on(config: &Path, out: &Path, listen: &str) -> Server {
        let mut child = Command::new(BIN)
            .args(["study", "--config"])
            .arg(config)
            .arg("--out")
            .arg(out)
            .args(["--listen", listen])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
        let (mut start, mut experimenter, mut said) = (None, None, String::new());
        while start.is_none() || experimenter.is_none() {
            let Some(Ok(line)) = lines.next() else {
                let _ = child.kill();
                panic!("the study server ended before printing its URLs: {said}");
            };
            said.push_str(&line);
            said.push('\n');
            if let Some(u) = line.strip_prefix("start page: open ") {
                start = Some(u.to_string());
            }
            if let Some(u) = line.strip_prefix("experimenter page: open ") {
                experimenter = Some(u.to_string());
            }
        }
        // Keep reading, so that the server never blocks on a full pipe.
        std::thread::spawn(move || for _ in lines.map_while(Result::ok) {});
        let start = start.unwrap();
        let port = start
            .trim_start_matches("http://127.0.0.1:")
            .split('/')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        Server {
            child,
            port,
            start,
            experimenter: experimenter.unwrap(),
            said,
        }
    }

    pub fn token(url: &str) -> &str {
        url.rsplit("token=").next().unwrap()
    }

    /// A request; its status and body.
    pub fn request(&self, method: &str, target: &str, body: Option<Value>) -> (u16, String) {
        host_sim::study::simulate::request("127.0.0.1", self.port, method, target, body.as_ref())
            .expect("the study server answers")
    }

    pub fn get(&self, path: &str, token: &str) -> Value {
        let (status, body) = self.request("GET", &format!("{path}?token={token}"), None);
        assert_eq!(status, 200, "{body}");
        serde_json::from_str(&body).unwrap()
    }

    pub fn post(&self, path: &str, token: &str, body: Value) -> (u16, String) {
        self.request("POST", &format!("{path}?token={token}"), Some(body))
    }

    /// Joins participant `code`; their link.
    pub fn join(&self, code: &str) -> String {
        let (status, body) = self.post(
            "/api/join",
            Server::token(&self.start),
            json!({ "code": code }),
        );
        assert_eq!(status, 200, "{body}");
        let v: Value = serde_json::from_str(&body).unwrap();
        format!(
            "http://127.0.0.1:{}/?token={}",
            self.port,
            v["token"].as_str().unwrap()
        )
    }
}

/// The JSON lines of the file at `path` (none if it does not exist).
pub fn lines(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}
