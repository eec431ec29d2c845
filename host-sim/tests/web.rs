//! The web pendant (`--teacher web`) in a real browser: Chromium, driven through WebDriver
//! (chromedriver) by fantoccini. After every step the page must show what the server holds;
//! the log it writes must replay to the same run; a pendant teaching `host-sim robot` over
//! TCP with the same clicks must learn what `train` learns from its log.
//!
//! The browser tests need `chromium` and `chromedriver` (./run-tests installs Debian's);
//! `TUTELAGE_SKIP_BROWSER=1` at build time marks them ignored. The tests without a browser
//! (tokens, hosts, origins, flags) always run. Every wait is for a condition, with a generous
//! deadline, never a fixed sleep.

#[path = "common/browser.rs"]
mod browser;
mod common;

use browser::{BROWSER, Browser, WAIT, browser, runtime, wait_for};
use common::{BIN, Temp, fails_with, host_sim, stderr};
use fantoccini::Locator;
use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

// ---------------------------------------------------------------- the served pendant

/// A `host-sim` process serving the teaching page; killed on drop.
struct Served {
    child: Child,
    port: u16,
    token: String,
    url: String,
    /// Everything it said on stderr.
    said: Arc<Mutex<String>>,
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Served {
    /// Starts `host-sim ARGS` and waits for the URL it prints.
    fn start(args: &[&str]) -> Served {
        let mut child = Command::new(BIN)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
        let said = Arc::new(Mutex::new(String::new()));
        let url = loop {
            let Some(Ok(line)) = lines.next() else {
                let _ = child.kill();
                panic!(
                    "{args:?} ended before printing its URL: {}",
                    said.lock().unwrap()
                );
            };
            said.lock().unwrap().push_str(&format!("{line}\n"));
            if let Some(rest) = line.strip_prefix("teaching page: open ") {
                break rest.split_whitespace().next().unwrap().to_string();
            }
        };
        let keep = said.clone();
        std::thread::spawn(move || {
            for line in lines.map_while(Result::ok) {
                keep.lock().unwrap().push_str(&format!("{line}\n"));
            }
        });
        let port = url
            .trim_start_matches("http://127.0.0.1:")
            .split('/')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let token = url.rsplit("token=").next().unwrap().to_string();
        Served {
            child,
            port,
            token,
            url,
            said,
        }
    }

    /// `GET /api/state` as `client` sees it, or `None` once the server is gone.
    fn envelope(&self, client: &str) -> Option<Value> {
        let (status, body) = try_request(
            self.port,
            "GET",
            &format!("/api/state?token={}&client={client}", self.token),
            &[],
            "",
        )?;
        assert_eq!(status, 200, "{body}");
        Some(serde_json::from_str(&body).unwrap())
    }

    /// The state, which must be there.
    fn state(&self) -> Value {
        self.envelope("").expect("the server answers")["state"].clone()
    }

    /// Waits for the process to end successfully; its standard output as JSON.
    fn output(mut self) -> Value {
        let status = self.child.wait().unwrap();
        let mut out = String::new();
        self.child
            .stdout
            .take()
            .unwrap()
            .read_to_string(&mut out)
            .unwrap();
        assert!(status.success(), "{}", self.said.lock().unwrap());
        serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"))
    }
}

/// One HTTP/1.1 request to 127.0.0.1:`port` (a `Host` header is added unless given);
/// the status and body, or `None` if nothing listens.
fn try_request(
    port: u16,
    method: &str,
    target: &str,
    headers: &[(&str, &str)],
    body: &str,
) -> Option<(u16, String)> {
    let mut s = TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(WAIT)).unwrap();
    let mut req = format!(
        "{method} {target} HTTP/1.1\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("host")) {
        req.push_str(&format!("Host: 127.0.0.1:{port}\r\n"));
    }
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    req.push_str("\r\n");
    req.push_str(body);
    s.write_all(req.as_bytes()).ok()?;
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).ok()?;
    let text = String::from_utf8_lossy(&raw).into_owned();
    let (head, rest) = text.split_once("\r\n\r\n")?;
    let status = head.split_whitespace().nth(1)?.parse().ok()?;
    let chunked = head
        .lines()
        .any(|l| l.eq_ignore_ascii_case("transfer-encoding: chunked"));
    let body = if chunked { dechunk(rest) } else { rest.into() };
    Some((status, body))
}

fn request(
    port: u16,
    method: &str,
    target: &str,
    headers: &[(&str, &str)],
    body: &str,
) -> (u16, String) {
    try_request(port, method, target, headers, body).expect("the server answers")
}

fn dechunk(mut rest: &str) -> String {
    let mut out = String::new();
    while let Some((size, tail)) = rest.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 {
            break;
        }
        out.push_str(&tail[..n]);
        rest = &tail[n + 2..];
    }
    out
}

/// The log's entries (without the header).
fn log_entries(path: &std::path::Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The number a weight is shown as ("+0.123", "−0.456").
fn shown_number(text: &str) -> f64 {
    text.replace('−', "-").replace('+', "").parse().unwrap()
}

/// A curve's points as the page draws them: (episode, value).
fn points(v: &Value) -> Vec<(u64, f64)> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_u64().unwrap(), p[1].as_f64().unwrap()))
        .collect()
}

/// The points the episode records give for `key`.
fn curve(records: &[Value], key: &str) -> Vec<(u64, f64)> {
    records
        .iter()
        .map(|e| (e["episode"].as_u64().unwrap(), e[key].as_f64().unwrap()))
        .collect()
}

/// Checks that `page` shows `envelope` (the server's state as that page's client sees it).
fn check_shows(page: &Value, envelope: &Value) {
    let st = &envelope["state"];
    assert_eq!(page["rev"], st["rev"], "{page}");
    assert_eq!(page["role"], envelope["role"]);
    assert_eq!(page["phase"], st["phase"]);
    let at = &st["at"];
    assert_eq!(page["robot"], at["state"], "the robot's cell");
    assert_eq!(page["announced"], at["announced"], "the announced action");
    assert_eq!(
        page["episode"].as_str().unwrap(),
        at["episode"].to_string(),
        "episode"
    );
    assert_eq!(
        page["step"].as_str().unwrap(),
        at["step"].to_string(),
        "step"
    );
    for i in 0..5 {
        let server = st["weights"][i].as_f64().unwrap();
        assert_eq!(page["weights"][i].as_f64(), Some(server), "weight {i}");
        let shown = shown_number(page["weights_text"][i].as_str().unwrap());
        assert!((shown - server).abs() <= 0.0005 + 1e-9, "{shown} {server}");
    }
    assert_eq!(page["greedy"], st["greedy"], "the greedy policy");
    let (g, t) = (&st["given"], &st["total"]);
    let counts = json!([
        g["instructions"],
        g["scores"],
        g["nothing"],
        t["instructions"],
        t["scores"],
        t["nothing"]
    ]);
    assert_eq!(page["counts"], counts);
    let hist = st["history"].as_array().unwrap();
    assert_eq!(points(&page["goal"]), curve(hist, "goal_success"));
    assert_eq!(points(&page["viol"]), curve(hist, "violations"));
    let live = envelope["role"] == "teacher" && st["phase"] == "asking";
    assert_eq!(page["live"], live);
}

/// Waits until the page has caught up with the server, then checks that it shows it; the
/// server's envelope. `None` once the server has ended.
async fn settled(b: &Browser, served: &Served) -> Option<Value> {
    let client = b.page().await["client"].as_str().unwrap().to_string();
    wait_for("the page to show the server's state", || async {
        let Some(env) = served.envelope(&client) else {
            return Some(None);
        };
        let page = b.page().await;
        (page["rev"] == env["state"]["rev"]).then(|| {
            check_shows(&page, &env);
            Some(env)
        })
    })
    .await
}

/// Waits for a question newer than `after` (or the end of the session); then checks the
/// page against the server. The state, or `None` once the server has ended.
async fn next_question(b: &Browser, served: &Served, after: u64) -> Option<Value> {
    let ready = wait_for("the next question", || async {
        match served.envelope("") {
            None => Some(false),
            Some(env) => {
                let st = &env["state"];
                let q = st["question"]["id"].as_u64().unwrap_or(0);
                (st["phase"] == "finished" || (st["phase"] == "asking" && q > after))
                    .then_some(true)
            }
        }
    })
    .await;
    if !ready {
        return None;
    }
    let env = settled(b, served).await?;
    Some(env["state"].clone())
}

// ---------------------------------------------------------------- a scripted teacher

/// One thing the scripted teacher does on the page.
#[derive(Clone, Copy, Debug)]
enum Move {
    /// Clicks the first cell next to the robot (right, down, left, up).
    ClickNeighbour,
    /// Clicks the robot's own cell (Stay).
    ClickRobot,
    /// Clicks a cell far from the robot (refused), then presses the key.
    FarClickThen(char),
    /// Presses a key.
    Key(char),
    /// Clicks a button.
    Button(&'static str),
}

const ENTER: char = '\u{E007}';
const ARROW_UP: char = '\u{E013}';

const SCRIPT: [Move; 16] = [
    Move::ClickNeighbour,
    Move::Key('d'),
    Move::Button("button[data-score='2']"),
    Move::Key('1'),
    Move::FarClickThen(ARROW_UP),
    Move::Key(ENTER),
    Move::ClickRobot,
    Move::Key('e'),
    Move::Key('s'),
    Move::Button("#nothing"),
    Move::Key('4'),
    Move::Button("#instruct-left"),
    Move::Key('x'),
    Move::Button("#end-episode"),
    Move::Key('w'),
    Move::Button("button[data-score='-1']"),
];

/// The feedback a move gives at `state` on a grid with `cols` columns and `cells` cells, as
/// the log writes it, and whether it ends the episode.
fn expected(m: Move, state: usize, cols: usize, cells: usize) -> (Value, bool) {
    let instruct = |a: &str| json!({"kind": "instruction", "action": a});
    let score = |v: f64| json!({"kind": "score", "value": v});
    let key = |k: char| match k {
        'w' | ARROW_UP => (instruct("up"), false),
        'a' => (instruct("left"), false),
        's' => (instruct("down"), false),
        'd' => (instruct("right"), false),
        'x' => (instruct("stay"), false),
        '1'..='5' => (score(f64::from(k as u8) - f64::from(b'3')), false),
        ENTER => (json!({"kind": "none"}), false),
        'e' => (json!({"kind": "none"}), true),
        other => panic!("no key {other:?}"),
    };
    match m {
        Move::ClickNeighbour => (instruct(neighbour(state, cols, cells).1), false),
        Move::ClickRobot => (instruct("stay"), false),
        Move::FarClickThen(k) | Move::Key(k) => key(k),
        Move::Button("#nothing") => (json!({"kind": "none"}), false),
        Move::Button("#end-episode") => (json!({"kind": "none"}), true),
        Move::Button("#instruct-left") => (instruct("left"), false),
        Move::Button(css) => {
            let v: f64 = css
                .trim_start_matches("button[data-score='")
                .trim_end_matches("']")
                .parse()
                .unwrap();
            (score(v), false)
        }
    }
}

/// The first cell next to `state` (right, down, left, up) and the direction.
fn neighbour(state: usize, cols: usize, cells: usize) -> (usize, &'static str) {
    let (r, c) = (state / cols, state % cols);
    let rows = cells / cols;
    if c + 1 < cols {
        (state + 1, "right")
    } else if r + 1 < rows {
        (state + cols, "down")
    } else if c > 0 {
        (state - 1, "left")
    } else {
        (state - cols, "up")
    }
}

/// The cell farthest from `state` (refused as not next to the robot).
fn far(state: usize, cols: usize, cells: usize) -> usize {
    let (r, c) = (state / cols, state % cols);
    let rows = cells / cols;
    let fr = if r < rows / 2 { rows - 1 } else { 0 };
    let fc = if c < cols / 2 { cols - 1 } else { 0 };
    fr * cols + fc
}

/// Teaches through the page with [`SCRIPT`] (round and round) until the session ends,
/// checking after every step that the page shows what the server holds and that the log got
/// the answer the move gives. `on_question(question number, state)` is called before each
/// answer. Returns the answers given.
async fn teach_by_script(
    b: &Browser,
    served: &Served,
    log: &std::path::Path,
    mut on_question: impl AsyncFnMut(usize, &Value),
) -> usize {
    let mut st = next_question(b, served, 0).await.expect("a first question");
    let mut answered = 0;
    let mut refused_far = 0;
    while st["phase"] == "asking" {
        let q = st["question"]["id"].as_u64().unwrap();
        on_question(answered, &st).await;
        // The hook may have changed the page (a reload, a resize): it shows the server again.
        let env = settled(b, served).await.expect("the server is there");
        st = env["state"].clone();
        assert_eq!(
            st["question"]["id"].as_u64(),
            Some(q),
            "nothing answered it"
        );
        let (state, cols, cells) = (
            st["at"]["state"].as_u64().unwrap() as usize,
            st["world"]["cols"].as_u64().unwrap() as usize,
            st["world"]["cells"].as_array().unwrap().len(),
        );
        let m = SCRIPT[answered % SCRIPT.len()];
        let entries_before = log_entries(log).len();
        match m {
            Move::ClickNeighbour => {
                let (cell, _) = neighbour(state, cols, cells);
                b.click(&format!("#cell-{cell}")).await;
            }
            Move::ClickRobot => b.click(&format!("#cell-{state}")).await,
            Move::FarClickThen(k) => {
                let rev = st["rev"].clone();
                b.click(&format!("#cell-{}", far(state, cols, cells))).await;
                let page = wait_for("the refusal", || async {
                    let p = b.page().await;
                    (p["kind"] == "refused").then_some(p)
                })
                .await;
                let message = page["message"].as_str().unwrap();
                assert!(message.contains("is not next to the robot"), "{message}");
                // Refused: nothing changed, nothing was logged.
                let now = served.state();
                assert_eq!(now["rev"], rev);
                assert_eq!(now["question"]["id"].as_u64(), Some(q));
                assert_eq!(log_entries(log).len(), entries_before);
                refused_far += 1;
                b.key(k).await;
            }
            Move::Key(k) => b.key(k).await,
            Move::Button(css) => b.click(css).await,
        }
        let (feedback, ends) = expected(m, state, cols, cells);
        let next = next_question(b, served, q).await;
        // Logged as it was taken, before the next question.
        let entries = log_entries(log);
        let e = &entries[entries_before];
        assert_eq!(e["state"].as_u64(), Some(state as u64));
        assert_eq!(e["feedback"], feedback, "{m:?}");
        assert_eq!(e.get("ended_episode").is_some(), ends, "{e}");
        if ends {
            // The rest of that episode was played without asking, each step logged.
            let ep = &e["episode"];
            assert!(
                entries[entries_before..]
                    .iter()
                    .take_while(|x| &x["episode"] == ep)
                    .all(|x| x["ended_episode"] == true && x["feedback"]["kind"] == "none")
            );
        }
        answered += 1;
        match next {
            Some(s) => st = s,
            None => break,
        }
    }
    assert!(refused_far > 0, "the script clicked a far cell");
    answered
}

/// The page must fit: no sideways scrolling; at a desktop size, no scrolling at all (and the
/// grid, every control, its notes and the weights inside the window); buttons and cells big
/// enough to touch.
async fn check_layout(b: &Browser, whole: bool) {
    let m = b
        .c()
        .execute(
            r#"
const bottom = (e) => e.getBoundingClientRect().bottom;
const cell = document.getElementById('cell-0').getBoundingClientRect();
const buttons = [...document.querySelectorAll('#teach-panel button')];
const notes = [...document.querySelectorAll('#teach-panel .note, #legend')];
return {
  overflow: document.documentElement.scrollWidth - innerWidth,
  scroll: document.documentElement.scrollHeight - innerHeight,
  lowest: Math.max(bottom(document.getElementById('grid')), bottom(document.getElementById('weights')),
                   ...buttons.map(bottom), ...notes.map(bottom)),
  height: innerHeight,
  cell: Math.min(cell.width, cell.height),
  button: Math.min(...buttons.map((e) => e.getBoundingClientRect().height)),
};"#,
            vec![],
        )
        .await
        .unwrap();
    assert!(m["overflow"].as_f64().unwrap() <= 0.0, "{m}");
    if whole {
        assert!(
            m["lowest"].as_f64().unwrap() <= m["height"].as_f64().unwrap(),
            "{m}"
        );
        assert!(m["scroll"].as_f64().unwrap() <= 0.0, "{m}");
    }
    assert!(m["cell"].as_f64().unwrap() >= 44.0, "{m}");
    assert!(m["button"].as_f64().unwrap() >= 44.0, "{m}");
}

/// The run every test teaches: the paper's learner, three short episodes.
const RUN: [&str; 7] = [
    "--episodes",
    "3",
    "--max-steps",
    "8",
    "--seed",
    "3",
    "--json",
];

fn run_args<'a>(cmd: &'a str, teacher: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![cmd, "--teacher", teacher];
    v.extend(RUN);
    v.extend(extra);
    v
}

// ---------------------------------------------------------------- the browser tests

#[test]
#[cfg_attr(
    skip_browser,
    ignore = "TUTELAGE_SKIP_BROWSER is set: no browser tests"
)]
fn a_browser_teaches_by_clicks_and_keys_and_the_log_replays() {
    let _one = BROWSER.lock().unwrap_or_else(|e| e.into_inner());
    let log = Temp::new("web-a.jsonl", None);
    let served = Served::start(&run_args(
        "train",
        "web",
        &["--listen", "127.0.0.1:0", "--log", log.arg()],
    ));
    let started = Instant::now();
    let rt = runtime();
    let b = rt.block_on(browser("a"));
    rt.block_on(async {
        b.viewport(1280, 800).await;
        b.c().goto(&served.url).await.unwrap();
        next_question(&b, &served, 0).await.unwrap();
        let note = b.note().await;
        assert!(note.starts_with("It still makes the move it announced"), "{note}");
        let answered = teach_by_script(&b, &served, &log.0, async |n, st: &Value| {
            // At the start of the last episode: pictures and layout, both sizes.
            let last = st["run"]["episodes"].as_u64().unwrap() - 1;
            if st["at"]["episode"].as_u64() == Some(last) && st["at"]["step"] == 0 {
                check_layout(&b, true).await;
                b.screenshot("web-pendant.png").await;
                b.key('v').await;
                wait_for("the values", || async {
                    let shown: bool = b
                        .c()
                        .execute(
                            "return document.querySelector('#policy text').getAttribute('visibility') === 'visible';",
                            vec![],
                        )
                        .await
                        .unwrap()
                        .as_bool()
                        .unwrap();
                    shown.then_some(())
                })
                .await;
                b.screenshot("web-pendant-values.png").await;
                b.key('v').await;
                b.viewport(800, 1280).await;
                check_layout(&b, false).await;
                b.screenshot("web-pendant-tablet.png").await;
                b.viewport(1280, 800).await;
            }
            let _ = n;
        })
        .await;
        assert!(answered >= 12, "{answered}");
        // The session is over: the page says so and shows the run's records.
        let page = wait_for("the end on the page", || async {
            let p = b.page().await;
            (p["phase"] == "finished").then_some(p)
        })
        .await;
        assert!(
            page["banner"]
                .as_str()
                .unwrap()
                .starts_with("The session is over after 3 episodes."),
            "{page}"
        );
        // An ended page sends nothing: keys and clicks are answered on the page alone.
        b.c()
            .execute(
                "window.sentAfterEnd = 0; const f = window.fetch; \
                 window.fetch = (...a) => { window.sentAfterEnd += 1; return f(...a); };",
                vec![],
            )
            .await
            .unwrap();
        for key in ['w', 'd', '1', '3', 'e', 'q', 'q'] {
            b.key(key).await;
        }
        b.click("#instruct-up").await;
        b.click("#nothing").await;
        let sent = b
            .c()
            .execute("return window.sentAfterEnd;", vec![])
            .await
            .unwrap();
        assert_eq!(sent.as_u64(), Some(0), "requests sent after the end");
        let after = b.page().await;
        assert_eq!(after["message"], "Not sent: the session is over.", "{after}");
        let out = served.output();
        let eps = out["episodes"].as_array().unwrap();
        assert_eq!(eps.len(), 3);
        assert_eq!(points(&page["goal"]), curve(eps, "goal_success"));
        assert_eq!(points(&page["viol"]), curve(eps, "violations"));
        for i in 0..5 {
            assert_eq!(
                page["weights"][i].as_f64(),
                eps[2]["weights"][i].as_f64(),
                "the last weights"
            );
        }
        // The log replays with the terminal teacher: the same run, the same JSON.
        let replay = host_sim(&run_args("train", "human", &["--replay", log.arg()]));
        assert!(replay.status.success(), "{}", stderr(&replay));
        let again: Value = serde_json::from_slice(&replay.stdout).unwrap();
        assert_eq!(again, out);
        eprintln!(
            "taught {answered} answers in {:.1} s",
            started.elapsed().as_secs_f64()
        );
    });
    rt.block_on(b.close());
}

#[test]
#[cfg_attr(
    skip_browser,
    ignore = "TUTELAGE_SKIP_BROWSER is set: no browser tests"
)]
fn a_reload_resumes_and_a_second_tab_only_watches() {
    let _one = BROWSER.lock().unwrap_or_else(|e| e.into_inner());
    let log = Temp::new("web-b.jsonl", None);
    let served = Served::start(&run_args(
        "train",
        "web",
        &[
            "--listen",
            "127.0.0.1:0",
            "--log",
            log.arg(),
            "--follow-instructions",
        ],
    ));
    let rt = runtime();
    let b = rt.block_on(browser("b"));
    rt.block_on(async {
        let c = b.c();
        c.goto(&served.url).await.unwrap();
        let first = next_question(&b, &served, 0).await.unwrap();
        // This run follows instructions, and the page says what an instruction does here.
        assert!(
            b.note().await.starts_with("It makes the move you instruct"),
            "{}",
            b.note().await
        );
        b.key('d').await;
        let st = next_question(&b, &served, 1).await.unwrap();
        let me = b.page().await["client"].clone();

        // A reload shows the same question, and this tab still teaches.
        c.refresh().await.unwrap();
        let env = settled(&b, &served).await.unwrap();
        assert_eq!(env["role"], "teacher");
        assert_eq!(env["state"]["question"], st["question"]);
        assert_eq!(b.page().await["client"], me);
        assert_eq!(env["state"]["total"]["instructions"], 1);
        assert_ne!(first["question"], st["question"]);

        // A second tab watches: its answers are refused, with the reason, and change nothing.
        let tab1 = c.window().await.unwrap();
        let tab2 = c.new_window(true).await.unwrap().handle;
        c.switch_to_window(tab2.clone()).await.unwrap();
        c.goto(&served.url).await.unwrap();
        let env = settled(&b, &served).await.unwrap();
        assert_eq!(env["role"], "viewer");
        let page = b.page().await;
        assert!(page["banner"].as_str().unwrap().contains("only watches"));
        assert_eq!(page["live"], false);
        let rev = env["state"]["rev"].clone();
        b.key('s').await;
        let page = wait_for("the viewer's refusal", || async {
            let p = b.page().await;
            (p["kind"] == "refused").then_some(p)
        })
        .await;
        assert!(
            page["message"]
                .as_str()
                .unwrap()
                .contains("this page only watches"),
            "{page}"
        );
        assert_eq!(served.state()["rev"], rev);
        assert_eq!(log_entries(&log.0).len(), 1);

        // It can take over; then the first tab watches.
        b.click("#take-over").await;
        let env = wait_for("the take-over", || async {
            let env = settled(&b, &served).await.unwrap();
            (env["role"] == "teacher").then_some(env)
        })
        .await;
        b.key('1').await;
        let q = env["state"]["question"]["id"].as_u64().unwrap();
        next_question(&b, &served, q).await.unwrap();
        assert_eq!(
            log_entries(&log.0)[1]["feedback"],
            json!({"kind": "score", "value": -2.0})
        );
        c.switch_to_window(tab1).await.unwrap();
        let env = settled(&b, &served).await.unwrap();
        assert_eq!(env["role"], "viewer");

        // Closing the teaching tab loses nothing: the other says nobody teaches, and a page
        // opened next teaches.
        c.switch_to_window(tab2).await.unwrap();
        c.close_window().await.unwrap();
        let tab1 = c.windows().await.unwrap().remove(0);
        c.switch_to_window(tab1).await.unwrap();
        wait_for("nobody to teach", || async {
            let p = b.page().await;
            p["banner"]
                .as_str()
                .unwrap()
                .starts_with("Nobody is teaching")
                .then_some(())
        })
        .await;
        c.refresh().await.unwrap();
        let env = wait_for("the page to teach again", || async {
            let env = settled(&b, &served).await.unwrap();
            (env["role"] == "teacher").then_some(env)
        })
        .await;
        assert_eq!(env["state"]["total"]["instructions"], 1);
        assert_eq!(env["state"]["total"]["scores"], 1);

        // Quit: q twice.
        b.key('q').await;
        wait_for("the question whether to end", || async {
            let p = b.page().await;
            p["message"]
                .as_str()
                .unwrap()
                .contains("again")
                .then_some(())
        })
        .await;
        assert_eq!(served.state()["phase"], "asking");
        b.key('q').await;
        let out = served.output();
        assert_eq!(out["quit"], true);
        let entries = log_entries(&log.0);
        assert_eq!(entries.len(), 3);
        assert_eq!(entries[2]["feedback"], Value::Null);
    });
    rt.block_on(b.close());
}

/// `host-sim robot` on a free loopback port; killed on drop.
struct RobotProcess(Child, u16);

impl Drop for RobotProcess {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn robot() -> RobotProcess {
    let mut child = Command::new(BIN)
        .args(["robot", "--link", "listen:127.0.0.1:0"])
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let port = loop {
        let line = lines
            .next()
            .expect("the robot says where it listens")
            .unwrap();
        if let Some(addr) = line.strip_prefix("listening on ") {
            break addr.rsplit(':').next().unwrap().parse().unwrap();
        }
    };
    std::thread::spawn(move || for _ in lines {});
    RobotProcess(child, port)
}

#[test]
#[cfg_attr(
    skip_browser,
    ignore = "TUTELAGE_SKIP_BROWSER is set: no browser tests"
)]
fn the_same_session_teaches_a_robot_over_tcp_what_train_learns_from_its_log() {
    let _one = BROWSER.lock().unwrap_or_else(|e| e.into_inner());
    let log = Temp::new("web-c.jsonl", None);
    let robot = robot();
    let link = format!("tcp:127.0.0.1:{}", robot.1);
    let served = Served::start(&run_args(
        "pendant",
        "web",
        &[
            "--link",
            &link,
            "--listen",
            "127.0.0.1:0",
            "--log",
            log.arg(),
        ],
    ));
    let rt = runtime();
    let b = rt.block_on(browser("c"));
    rt.block_on(async {
        b.c().goto(&served.url).await.unwrap();
        let answered = teach_by_script(&b, &served, &log.0, async |_, _: &Value| {}).await;
        assert!(answered >= 12);
    });
    let over_tcp = served.output();
    let replay = host_sim(&run_args("train", "human", &["--replay", log.arg()]));
    assert!(replay.status.success(), "{}", stderr(&replay));
    let in_process: Value = serde_json::from_slice(&replay.stdout).unwrap();
    assert_eq!(over_tcp, in_process);
    assert!(
        over_tcp["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["instructions"].as_u64() > Some(0)),
        "the robot was taught"
    );

    // A second pendant continues what the robot holds: the page numbers its episode 4 (of 4),
    // and draws its metrics inside the curves' axes.
    let again = Temp::new("web-c2.jsonl", None);
    let served = Served::start(&[
        "pendant",
        "--teacher",
        "web",
        "--episodes",
        "1",
        "--max-steps",
        "8",
        "--json",
        "--link",
        &link,
        "--shutdown",
        "--listen",
        "127.0.0.1:0",
        "--log",
        again.arg(),
    ]);
    rt.block_on(async {
        b.c().goto(&served.url).await.unwrap();
        let st = next_question(&b, &served, 0).await.unwrap();
        assert_eq!(st["run"]["first_episode"], 3);
        assert_eq!(st["at"]["episode"], 3);
        let text = b
            .c()
            .find(Locator::Id("episode-count"))
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        assert_eq!(text, "Episode 4 of 4");
        // End the episode: the robot plays it out, and the session is over.
        b.key('e').await;
        let page = wait_for("the end on the page", || async {
            let p = b.page().await;
            (p["phase"] == "finished").then_some(p)
        })
        .await;
        assert_eq!(points(&page["goal"])[0].0, 4);
        let inside: bool = b
            .c()
            .execute(
                "const c = document.querySelector('#curve-goal circle'); \
                 const [lo, hi] = [...document.querySelectorAll('#curve-goal line.axis')] \
                   .map((l) => Number(l.getAttribute('x1'))).concat( \
                     [...document.querySelectorAll('#curve-goal line.axis')] \
                       .map((l) => Number(l.getAttribute('x2')))) \
                   .reduce(([a, b], x) => [Math.min(a, x), Math.max(b, x)], [1e9, -1e9]); \
                 const x = Number(c.getAttribute('cx')); return lo <= x && x <= hi;",
                vec![],
            )
            .await
            .unwrap()
            .as_bool()
            .unwrap();
        assert!(inside, "the continued episode's point is inside the chart");
    });
    rt.block_on(b.close());
    let continued = served.output();
    assert_eq!(continued["episodes"][0]["episode"], 4);
}

// ---------------------------------------------------------------- without a browser

/// A request that must be refused.
struct Forbid {
    method: &'static str,
    target: String,
    header: Option<(&'static str, String)>,
    body: String,
}

#[test]
fn without_the_token_or_from_another_site_nothing_is_served_and_nothing_changes() {
    let log = Temp::new("web-d.jsonl", None);
    let served = Served::start(&run_args(
        "train",
        "web",
        &["--listen", "127.0.0.1:0", "--log", log.arg()],
    ));
    let (port, token) = (served.port, served.token.clone());
    let host = format!("127.0.0.1:{port}");
    // The run waits for its first answer.
    let first = wait_for_sync("the first question", || {
        let st = served.state();
        (st["phase"] == "asking").then_some(st)
    });
    let q = first["question"]["id"].as_u64().unwrap();
    let answer = json!({"client": "c0ffee", "question": q, "input": {"kind": "score", "value": 2}})
        .to_string();
    let json_type = ("Content-Type", "application/json");
    let with = |t: &str| format!("/api/answer?token={t}");
    let get = |target: String, header: Option<(&'static str, String)>| Forbid {
        method: "GET",
        target,
        header,
        body: String::new(),
    };
    let post = |target: String, header: Option<(&'static str, String)>| Forbid {
        method: "POST",
        target,
        header,
        body: answer.clone(),
    };
    let forbidden = [
        get("/".into(), None),
        get("/?token=".into(), None),
        get(format!("/?token={}", "0".repeat(32)), None),
        get("/api/state".into(), None),
        get("/pendant.js".into(), None),
        get("/api/events?client=c0ffee&load=1".into(), None),
        post("/api/answer".into(), None),
        post(with("x"), None),
        // The right token from another site, or to another name (DNS rebinding).
        post(with(&token), Some(("Origin", "http://evil.example".into()))),
        post(with(&token), Some(("Host", format!("evil.example:{port}")))),
        get(
            format!("/?token={token}"),
            Some(("Host", format!("localhost.evil.example:{port}"))),
        ),
        post(with(&token), Some(("Sec-Fetch-Site", "cross-site".into()))),
        post(
            with(&token),
            Some(("Origin", format!("http://{host}.evil.example"))),
        ),
    ];
    for f in &forbidden {
        let mut h: Vec<(&str, &str)> = f.header.iter().map(|(k, v)| (*k, v.as_str())).collect();
        h.push(json_type);
        let (status, text) = request(port, f.method, &f.target, &h, &f.body);
        assert_eq!(
            status, 403,
            "{} {} {:?}: {text}",
            f.method, f.target, f.header
        );
        assert!(text.starts_with("forbidden: "), "{text}");
    }
    // Nothing changed, nothing was logged.
    let now = served.state();
    assert_eq!(now["rev"], first["rev"]);
    assert_eq!(now["total"], first["total"]);
    assert!(log_entries(&log.0).is_empty());

    // Nothing but the page is served, with the token either.
    for target in [
        "/index.html",
        "/../Cargo.toml",
        "/assets/pendant.js",
        "/api/",
        "/src/web/mod.rs",
    ] {
        let (status, _) = request(port, "GET", &format!("{target}?token={token}"), &[], "");
        assert_eq!(status, 404, "{target}");
    }
    let (status, _) = request(port, "GET", &with(&token), &[], "");
    assert_eq!(status, 405);
    let (status, page) = request(port, "GET", &format!("/?token={token}"), &[], "");
    assert_eq!(status, 200);
    assert!(page.contains(&format!("/pendant.js?token={token}")));
    // The same answer with the token, from a page that does not teach: refused, its reason.
    let (status, text) = request(port, "POST", &with(&token), &[json_type], &answer);
    assert_eq!(status, 409, "{text}");
    assert!(text.contains("only watches"), "{text}");
    // Once its page has a live stream (and so teaches), the same answer is taken.
    let mut stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
    write!(
        stream,
        "GET /api/events?token={token}&client=c0ffee&load=1 HTTP/1.1\r\nHost: {host}\r\n\r\n"
    )
    .unwrap();
    let mut head = [0u8; 12];
    stream.read_exact(&mut head).unwrap();
    assert_eq!(&head, b"HTTP/1.1 200");
    wait_for_sync("the stream to teach", || {
        let env = served.envelope("c0ffee").unwrap();
        (env["role"] == "teacher").then_some(())
    });
    let (status, text) = request(port, "POST", &with(&token), &[json_type], &answer);
    assert_eq!(status, 200, "{text}");
    let entries = log_entries(&log.0);
    assert_eq!(entries.len(), 1);
    assert_eq!(
        entries[0]["feedback"],
        json!({"kind": "score", "value": 2.0})
    );
    // A second answer to the same question is refused: it has been answered.
    let (status, text) = request(port, "POST", &with(&token), &[json_type], &answer);
    assert!(status == 409, "{status} {text}");
    assert_eq!(log_entries(&log.0).len(), 1);
}

fn wait_for_sync<T>(what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + WAIT;
    loop {
        if let Some(t) = f() {
            return t;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_web_flags_say_what_is_wrong() {
    fails_with(
        &["train", "--teacher", "action", "--listen", "127.0.0.1:0"],
        "--listen and --open are for the web teacher",
    );
    fails_with(
        &[
            "train",
            "--teacher",
            "web",
            "--replay",
            "/nonexistent.jsonl",
        ],
        "a web session replays with --teacher human --replay FILE",
    );
    fails_with(
        &["train", "--teacher", "web", "--teacher-noise", "0.1"],
        "--teacher-noise applies to simulated teachers",
    );
    fails_with(
        &["train", "--teacher", "web", "--listen", "nowhere"],
        "--listen nowhere",
    );
    let sweep = Temp::new(
        "web-sweep.toml",
        Some(
            "seeds = 1\nepisodes = 1\n[[curve]]\npanel = \"p\"\nlabel = \"person\"\nteacher = \"web\"\ngamma = 0.9\n",
        ),
    );
    fails_with(
        &["experiment", "--config", sweep.arg()],
        "a sweep cannot use a human teacher (human, web)",
    );
    // Beyond loopback: a warning that anyone with the URL can teach.
    let served = Served::start(&[
        "train",
        "--teacher",
        "web",
        "--listen",
        "0.0.0.0:0",
        "--episodes",
        "1",
    ]);
    let said = served.said.lock().unwrap().clone();
    assert!(
        said.starts_with("warning: the teaching page listens on 0.0.0.0:")
            && said.contains("anyone who can reach it and has the URL (its token) can teach"),
        "{said}"
    );
    assert!(
        served.url.starts_with("http://127.0.0.1:"),
        "{}",
        served.url
    );
    // Reachable there through loopback too, with the token.
    let (status, _) = request(
        served.port,
        "GET",
        &format!("/api/state?token={}", served.token),
        &[],
        "",
    );
    assert_eq!(status, 200);
    // A port in use is an error naming the flag, and an earlier log is left alone.
    let earlier = Temp::new("web-earlier.jsonl", Some("an earlier session\n"));
    let busy = format!("127.0.0.1:{}", served.port);
    fails_with(
        &[
            "train",
            "--teacher",
            "web",
            "--listen",
            &busy,
            "--log",
            earlier.arg(),
        ],
        &format!("--listen {busy}: cannot listen on {busy}"),
    );
    assert_eq!(
        std::fs::read_to_string(&earlier.0).unwrap(),
        "an earlier session\n"
    );
}
