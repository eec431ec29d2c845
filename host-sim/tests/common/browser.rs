//! The browser of the browser tests: chromedriver and a headless Chromium with a fresh
//! profile, driven by fantoccini; what the pendant's page shows, read from its elements;
//! waiting for a condition. Shared by tests/web.rs and tests/study_browser.rs (each includes
//! it with `#[path]`: only the browser tests build it).
#![allow(dead_code)]

use fantoccini::actions::{InputSource, KeyAction, KeyActions};
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{Value, json};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use super::common::Temp;

/// How long any condition may take to come true on a loaded machine.
pub const WAIT: Duration = Duration::from_secs(90);

/// One browser at a time: each is a few processes, and the machine may have two cores.
pub static BROWSER: Mutex<()> = Mutex::new(());

/// chromedriver and the Chromium it drives, with a fresh profile; both end on drop.
pub struct Browser {
    client: Option<Client>,
    _driver: Driver,
    _profile: Temp,
}

/// chromedriver, in its own process group with the browsers it starts: dropped (a test
/// that failed, a session that could not be created), they all end.
pub struct Driver(Child);

impl Drop for Driver {
    fn drop(&mut self) {
        let pgid = self.0.id();
        let _ = Command::new("kill")
            .args(["-s", "KILL", "--", &format!("-{pgid}")])
            .status();
        let _ = self.0.wait();
    }
}

pub fn program(var: &str, default: &str) -> String {
    std::env::var(var).unwrap_or_else(|_| default.to_string())
}

pub async fn browser(name: &str) -> Browser {
    use std::os::unix::process::CommandExt;
    let driver_bin = program("TUTELAGE_CHROMEDRIVER", "chromedriver");
    let chromium = program("TUTELAGE_CHROMIUM", "/usr/bin/chromium");
    let mut driver = Driver(
        Command::new(&driver_bin)
            .arg("--port=0")
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn()
            .unwrap_or_else(|e| {
                panic!(
                    "cannot start {driver_bin} ({e}): install chromium and chromium-driver \
                     (./run-tests does), or build with TUTELAGE_SKIP_BROWSER=1 to skip these \
                     tests"
                )
            }),
    );
    let mut lines = BufReader::new(driver.0.stdout.take().unwrap()).lines();
    let port: u16 = loop {
        let line = lines
            .next()
            .expect("chromedriver says where it listens")
            .unwrap();
        if let Some(rest) = line.split("started successfully on port ").nth(1) {
            break rest.trim_end_matches('.').trim().parse().unwrap();
        }
    };
    std::thread::spawn(move || for _ in lines {});
    let profile = Temp::new(&format!("chromium-{name}"), None);
    let caps = json!({
        "browserName": "chrome",
        "goog:chromeOptions": {
            "binary": chromium,
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage",
                format!("--user-data-dir={}", profile.arg()),
                "--window-size=1280,800",
            ],
        },
    });
    let Value::Object(caps) = caps else {
        unreachable!()
    };
    let client = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{port}"))
        .await
        .unwrap_or_else(|e| panic!("no browser session from {driver_bin} / {chromium}: {e}"));
    Browser {
        client: Some(client),
        _driver: driver,
        _profile: profile,
    }
}

impl Browser {
    pub fn c(&self) -> &Client {
        self.client.as_ref().unwrap()
    }

    pub async fn close(mut self) {
        if let Some(c) = self.client.take() {
            let _ = c.close().await;
        }
    }

    /// Sets the page's viewport (not the window) to `w` x `h` CSS pixels. The window's frame
    /// is what its outer size has beyond the page's, read in one go; on a loaded machine the
    /// page may report a resize a moment after the command returns, so the size is set until
    /// the page reports it (a late reading gives the same frame, so the same command again).
    pub async fn viewport(&self, w: i64, h: i64) {
        let c = self.c();
        wait_for(&format!("a {w} x {h} viewport"), || async {
            let v = c
                .execute(
                    "return [innerWidth, innerHeight, outerWidth, outerHeight];",
                    vec![],
                )
                .await
                .unwrap();
            let n: Vec<i64> = (0..4).map(|i| v[i].as_i64().unwrap()).collect();
            if (n[0], n[1]) == (w, h) {
                return Some(());
            }
            c.set_window_size((w + n[2] - n[0]) as u32, (h + n[3] - n[1]) as u32)
                .await
                .unwrap();
            None
        })
        .await;
    }

    pub async fn key(&self, key: char) {
        let keys = KeyActions::new("keyboard".into())
            .then(KeyAction::Down { value: key })
            .then(KeyAction::Up { value: key });
        self.c().perform_actions(keys).await.unwrap();
    }

    pub async fn click(&self, css: &str) {
        self.c()
            .find(Locator::Css(css))
            .await
            .unwrap_or_else(|e| panic!("{css}: {e}"))
            .click()
            .await
            .unwrap_or_else(|e| panic!("click {css}: {e}"));
    }

    /// What the page shows, read from its elements.
    pub async fn page(&self) -> Value {
        self.c()
            .execute(
                r#"
const $ = (id) => document.getElementById(id);
const b = document.body, r = $('robot');
const circles = (id) => [...document.querySelectorAll('#' + id + ' circle')]
  .map((c) => [Number(c.dataset.episode), Number(c.dataset.value)]);
const w = [0, 1, 2, 3, 4].map((i) => $('w-' + i));
return {
  client: sessionStorage.getItem('tutelage-client'),
  rev: Number(b.dataset.rev), role: b.dataset.role, phase: b.dataset.phase,
  robot: r && r.getAttribute('visibility') === 'visible' ? Number(r.dataset.cell) : null,
  announced: r && r.dataset.announced ? r.dataset.announced : null,
  weights: w.map((e) => (e ? Number(e.dataset.value) : null)),
  weights_text: w.map((e) => (e ? e.textContent : null)),
  episode: $('episode-count').dataset.episode, step: $('step-count').dataset.step,
  counts: ['n-instr-ep', 'n-score-ep', 'n-none-ep', 'n-instr', 'n-score', 'n-none']
    .map((id) => Number($(id).textContent)),
  message: $('message').textContent, kind: $('message').dataset.kind,
  goal: circles('curve-goal'), viol: circles('curve-viol'),
  greedy: [...document.querySelectorAll('#policy path')].map((p) => p.dataset.action),
  live: $('nothing').getAttribute('aria-disabled') === 'false',
  question: $('question').textContent,
  banner: $('banner').hidden ? '' : $('banner-text').textContent,
};"#,
                vec![],
            )
            .await
            .unwrap()
    }

    /// The note beside the instruct controls: what an instruction does in this run.
    pub async fn note(&self) -> String {
        self.c()
            .find(Locator::Id("instruct-note"))
            .await
            .unwrap()
            .text()
            .await
            .unwrap()
    }

    pub async fn screenshot(&self, name: &str) {
        let png = self.c().screenshot().await.unwrap();
        assert!(png.starts_with(b"\x89PNG"), "a PNG");
        let mut dirs = vec![std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))];
        if let Ok(d) = std::env::var("TUTELAGE_SCREENSHOTS") {
            dirs.push(d.into());
        }
        for d in dirs {
            let path = d.join(name);
            std::fs::write(&path, &png).unwrap();
            eprintln!("screenshot: {}", path.display());
        }
    }
}

/// Waits until `f` gives `Some`, polling; panics with `what` after [`WAIT`].
pub async fn wait_for<T, F, Fut>(what: &str, mut f: F) -> T
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Option<T>>,
{
    let deadline = Instant::now() + WAIT;
    loop {
        if let Some(t) = f().await {
            return t;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}
