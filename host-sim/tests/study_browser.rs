//! A study in a real browser: three participants and the experimenter's page at once, as
//! four tabs of one headless Chromium driven through WebDriver (the browser of
//! tests/web.rs, `common/browser.rs`). The participants join by entering their codes on the
//! start page, agree to the consent, teach both blocks of a Latin square on the pendant with
//! keys, and answer the questionnaires on the study's pages; the server is killed with
//! SIGKILL in the middle and started again on the same port and output, and the tabs go on.
//! Checked: assignment follows the study file, each tab sees only its own session, the
//! questionnaire's answers reach the log, the restart loses nothing, and the report's
//! numbers are the replays of the logs.
//!
//! Needs `chromium` and `chromedriver` as tests/web.rs does; `TUTELAGE_SKIP_BROWSER=1` at
//! build time marks it ignored.

#[path = "common/browser.rs"]
mod browser;
mod common;
#[path = "common/study_server.rs"]
mod study_server;

use browser::{BROWSER, browser, runtime, wait_for};
use common::{Temp, free_port, host_sim, stderr};
use fantoccini::Locator;
use fantoccini::wd::WindowHandle;
use serde_json::{Value, json};
use std::path::PathBuf;
use study_server::{Server, lines};

const STUDY: &str = r#"
title = "browser study"
assignment = "latin-square"

[texts]
welcome = "Welcome to the browser study."
consent = "We keep your code, your feedback and your answers."
instructions = "Teach the robot."
thanks = "Thank you, browser."

[[condition]]
name = "instruct"
feedback = ["instruction"]
episodes = 1
max_steps = 3
seed = 11

[[condition]]
name = "both"
episodes = 1
max_steps = 3
seed = 21

[[questionnaire.episode]]
id = "understood"
text = "It understood me."
kind = "likert"
min = 1
max = 5

[[questionnaire.end]]
id = "comments"
text = "Anything else?"
kind = "text"
optional = true
"#;

/// One participant's tab.
struct Tab {
    code: String,
    handle: WindowHandle,
    dir: PathBuf,
}

impl Tab {
    fn log(&self, block: usize) -> PathBuf {
        self.dir.join(format!("block-{block}.jsonl"))
    }

    fn responses(&self) -> Vec<Value> {
        lines(&self.dir.join("responses.jsonl"))
    }
}

#[test]
#[cfg_attr(
    skip_browser,
    ignore = "TUTELAGE_SKIP_BROWSER is set: no browser tests"
)]
fn three_participants_and_the_experimenter_in_chromium_through_a_restart() {
    let _one = BROWSER.lock().unwrap_or_else(|e| e.into_inner());
    let config = Temp::new("browser-study.toml", Some(STUDY));
    let out = Temp::new("browser-study-out", None);
    let listen = format!("127.0.0.1:{}", free_port());
    let server = Server::start_on(&config.0, &out.0, &listen);
    let rt = runtime();
    let b = rt.block_on(browser("study"));
    let c = b.c();
    let server = rt.block_on(async {
        // The experimenter's tab.
        let experimenter = c.window().await.unwrap();
        c.goto(&server.experimenter).await.unwrap();

        // Three participants arrive, each in a tab of their own, and enter their codes.
        let mut tabs = Vec::new();
        for code in ["P1", "P2", "P3"] {
            let handle = c.new_window(true).await.unwrap().handle;
            c.switch_to_window(handle.clone()).await.unwrap();
            c.goto(&server.start).await.unwrap();
            let welcome = wait_for("the start page", || async {
                let t = c.find(Locator::Id("welcome")).await.ok()?.text().await.ok()?;
                (!t.is_empty()).then_some(t)
            })
            .await;
            assert_eq!(welcome, "Welcome to the browser study.");
            c.find(Locator::Id("code"))
                .await
                .unwrap()
                .send_keys(code)
                .await
                .unwrap();
            b.click("#join").await;
            let consent = wait_for("the consent page", || async {
                let t = c.find(Locator::Id("consent-text")).await.ok()?.text().await.ok()?;
                (!t.is_empty()).then_some(t)
            })
            .await;
            assert_eq!(consent, "We keep your code, your feedback and your answers.");
            // Each sees their own code, and only theirs.
            let status = c.find(Locator::Id("status")).await.unwrap().text().await.unwrap();
            assert_eq!(status, format!("Participant {code}"));
            tabs.push(Tab {
                code: code.to_string(),
                handle,
                dir: out.0.join("participants").join(code),
            });
        }
        // A code taken is refused on the start page (in a tab of its own), with its reason.
        let other = c.new_window(true).await.unwrap().handle;
        c.switch_to_window(other).await.unwrap();
        c.goto(&server.start).await.unwrap();
        wait_for("the start page", || async {
            let t = c.find(Locator::Id("welcome")).await.ok()?.text().await.ok()?;
            (!t.is_empty()).then_some(())
        })
        .await;
        c.find(Locator::Id("code")).await.unwrap().send_keys("P2").await.unwrap();
        b.click("#join").await;
        let said = wait_for("the refusal", || async {
            let t = c.find(Locator::Id("message")).await.ok()?.text().await.ok()?;
            (!t.is_empty()).then_some(t)
        })
        .await;
        assert!(said.contains("participant code P2 is already taken"), "{said}");
        c.close_window().await.unwrap();

        // The experimenter's page lists them with the Latin square's orders.
        c.switch_to_window(experimenter.clone()).await.unwrap();
        let rows = wait_for("three participants on the experimenter's page", || async {
            let rows: Value = c
                .execute(
                    "return [...document.querySelectorAll('#participants tbody tr')].map((tr) => [...tr.children].map((td) => td.textContent));",
                    vec![],
                )
                .await
                .ok()?;
            (rows.as_array()?.len() == 3).then_some(rows)
        })
        .await;
        assert_eq!(rows[0][0], "P1");
        assert_eq!(rows[0][2], "instruct → both");
        assert_eq!(rows[1][2], "both → instruct");
        assert_eq!(rows[2][2], "instruct → both");

        // Each agrees; the pendant comes up in their tab.
        for t in &tabs {
            c.switch_to_window(t.handle.clone()).await.unwrap();
            b.click("#agree").await;
        }
        for t in &tabs {
            c.switch_to_window(t.handle.clone()).await.unwrap();
            asking(&b).await;
            assert!(t.responses()[0]["kind"] == "consent", "{}", t.code);
            // What the tab's page is served is this participant's session: its log is theirs.
            let log: Value = c
                .execute(
                    "return fetch('/api/state' + location.search + '&client=check').then((r) => r.json()).then((v) => v.state.run.log);",
                    vec![],
                )
                .await
                .unwrap();
            let log = log.as_str().unwrap_or_default().to_string();
            assert!(log.ends_with(&format!("participants/{}/block-1.jsonl", t.code)), "{log}");
        }

        // Teaching, one answer per tab in turn. P1's first block takes instructions only: its
        // page shows no score buttons (P2's, both kinds, does), and a score key is refused on
        // the page, nothing logged.
        let shown = async |t: &Tab| -> Value {
            c.switch_to_window(t.handle.clone()).await.unwrap();
            c.execute(
                "return [document.getElementById('instruct-group').offsetParent !== null, \
                 document.getElementById('score-group').offsetParent !== null];",
                vec![],
            )
            .await
            .unwrap()
        };
        assert_eq!(shown(&tabs[0]).await, json!([true, false]));
        assert_eq!(shown(&tabs[1]).await, json!([true, true]));
        c.switch_to_window(tabs[0].handle.clone()).await.unwrap();
        let before = lines(&tabs[0].log(1)).len();
        b.key('4').await;
        let refused = wait_for("the refusal of a score", || async {
            let m = b.page().await;
            (m["kind"] == "refused").then(|| m["message"].as_str().unwrap().to_string())
        })
        .await;
        assert!(refused.contains("this session takes no scores"), "{refused}");
        assert_eq!(lines(&tabs[0].log(1)).len(), before);
        for t in &tabs {
            c.switch_to_window(t.handle.clone()).await.unwrap();
            answer(&b, t, 1, 'w').await;
        }

        // The experimenter pauses P2 from their page: P2's key is refused with the reason,
        // nothing logged; then lets P2 go on.
        let control = async |action: &str| {
            c.switch_to_window(experimenter.clone()).await.unwrap();
            let script = format!(
                "const b = document.querySelector('#participants tr[data-code=\"P2\"] button[data-action=\"{action}\"]'); \
                 if (b) b.click(); return !!b;"
            );
            wait_for(&format!("the {action} button"), || async {
                (c.execute(&script, vec![]).await.ok()? == json!(true)).then_some(())
            })
            .await;
            wait_for(&format!("P2 {action}d"), || async {
                let r = server.get("/api/participants", study_server::Server::token(&server.experimenter));
                let paused = r["participants"][1]["paused"] == true;
                (paused == (action == "pause")).then_some(())
            })
            .await;
        };
        control("pause").await;
        c.switch_to_window(tabs[1].handle.clone()).await.unwrap();
        let before = lines(&tabs[1].log(1)).len();
        b.key('w').await;
        let refused = wait_for("the refusal while paused", || async {
            let m = b.page().await;
            (m["kind"] == "refused").then(|| m["message"].as_str().unwrap().to_string())
        })
        .await;
        assert!(refused.contains("the experimenter has paused this session"), "{refused}");
        assert_eq!(lines(&tabs[1].log(1)).len(), before);
        control("resume").await;

        // The server is killed and comes back on the same port and output.
        let held: Vec<Vec<Value>> = tabs.iter().map(|t| lines(&t.log(1))).collect();
        drop(server);
        let server = Server::start_on(&config.0, &out.0, &listen);
        for (t, h) in tabs.iter().zip(&held) {
            assert_eq!(&lines(&t.log(1)), h, "{}: nothing lost", t.code);
        }

        // Every tab goes on: the rest of each episode, its questionnaire, the next block, its
        // questionnaire, the end questionnaire.
        for (i, t) in tabs.iter().enumerate() {
            c.switch_to_window(t.handle.clone()).await.unwrap();
            if i == 2 {
                // P3 closes the page and opens its link again: the session is where it was.
                let link = c.current_url().await.unwrap();
                c.goto("about:blank").await.unwrap();
                c.goto(link.as_str()).await.unwrap();
                asking(&b).await;
                let step: Value = c
                    .execute("return document.getElementById('step-count').dataset.step;", vec![])
                    .await
                    .unwrap();
                let logged = lines(&t.log(1)).len() - 1;
                assert_eq!(step, json!(logged.to_string()), "P3 resumes at its next step");
            }
            for block in 1..=2 {
                while !at_questionnaire(&b, &format!("{}/0", block - 1)).await {
                    answer(&b, t, block, 'w').await;
                }
                let value = 2 + i as i64;
                c.find(Locator::Css(&format!("input[name=understood][value=\"{value}\"]")))
                    .await
                    .unwrap()
                    .click()
                    .await
                    .unwrap();
                b.click("#submit-answers").await;
                let answered = wait_for("the answers in the log", || async {
                    t.responses()
                        .into_iter()
                        .rev()
                        .find(|r| r["kind"] == "episode" && r["block"] == block - 1)
                })
                .await;
                assert_eq!(answered["answers"], json!([["understood", value]]), "{}", t.code);
            }
            assert!(at_questionnaire(&b, "end").await);
            let title = c
                .find(Locator::Id("questionnaire-title"))
                .await
                .unwrap()
                .text()
                .await
                .unwrap();
            assert_eq!(title, "Last questions");
            c.find(Locator::Css("textarea[name=comments]"))
                .await
                .unwrap()
                .send_keys(&format!("from the browser, {}", t.code))
                .await
                .unwrap();
            b.click("#submit-answers").await;
            let thanks = wait_for("the thanks", || async {
                let t = c.find(Locator::Id("thanks")).await.ok()?.text().await.ok()?;
                (!t.is_empty()).then_some(t)
            })
            .await;
            assert_eq!(thanks, "Thank you, browser.");
            let end = t.responses().into_iter().find(|r| r["kind"] == "end").unwrap();
            assert_eq!(
                end["answers"],
                json!([["comments", format!("from the browser, {}", t.code)]])
            );
        }

        // The experimenter's page sees everyone done, with their answers counted.
        c.switch_to_window(experimenter).await.unwrap();
        wait_for("everyone done on the experimenter's page", || async {
            let stages: Value = c
                .execute(
                    "return [...document.querySelectorAll('#participants tbody tr')].map((tr) => tr.children[3].textContent);",
                    vec![],
                )
                .await
                .ok()?;
            (stages == json!(["done", "done", "done"])).then_some(())
        })
        .await;
        server
    });
    rt.block_on(b.close());
    drop(server);

    // The report replays every log to the live run's records; its numbers are the replays'.
    let o = host_sim(&["study", "report", out.arg()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(
        text.contains("Every log replays to its learning curve bit for bit (6 blocks)"),
        "{text}"
    );
    let csv = std::fs::read_to_string(out.0.join("report/episodes.csv")).unwrap();
    let log = out.0.join("participants/P2/block-1.jsonl");
    let replayed = host_sim(&[
        "train",
        "--teacher",
        "human",
        "--replay",
        log.to_str().unwrap(),
        "--episodes",
        "1",
        "--max-steps",
        "3",
        "--seed",
        "22",
        "--json",
    ]);
    assert!(replayed.status.success(), "{}", stderr(&replayed));
    let replayed: Value = serde_json::from_slice(&replayed.stdout).unwrap();
    let e = &replayed["episodes"][0];
    let row = format!(
        "P2,both,1,1,{},{},{},",
        e["steps"], e["goal_success"], e["violations"]
    );
    assert!(csv.contains(&row), "{row} in\n{csv}");
}

/// Waits until the tab's pendant asks.
async fn asking(b: &browser::Browser) {
    wait_for("the pendant asking", || async {
        let p: Value = b
            .c()
            .execute(
                "return [document.body.dataset.phase, document.body.dataset.role];",
                vec![],
            )
            .await
            .ok()?;
        (p == json!(["asking", "teacher"])).then_some(())
    })
    .await;
}

/// Whether the tab shows questionnaire `at` (`block/episode` from 0, or `end`), waiting
/// until it shows that or the pendant asking. (A page that still shows the questionnaire
/// before, while it loads the next one, is neither.)
async fn at_questionnaire(b: &browser::Browser, at: &str) -> bool {
    wait_for(
        &format!("the pendant asking or questionnaire {at}"),
        || async {
            let p: Value = b
                .c()
                .execute(
                    "const q = document.getElementById('questionnaire'); \
                 return [document.body.dataset.phase || '', document.body.dataset.role || '', \
                 !!(q && !q.hidden && document.querySelector('#items fieldset')), \
                 document.body.dataset.at || ''];",
                    vec![],
                )
                .await
                .ok()?;
            if p[2] == true && p[3] == at {
                return Some(true);
            }
            (p[0] == "asking" && p[1] == "teacher").then_some(false)
        },
    )
    .await
}

/// Presses `key` in the tab (which asks) and waits for the answer in block `block`'s log.
async fn answer(b: &browser::Browser, t: &Tab, block: usize, key: char) {
    asking(b).await;
    let before = lines(&t.log(block)).len();
    b.key(key).await;
    wait_for("the answer in the log", || async {
        (lines(&t.log(block)).len() > before).then_some(())
    })
    .await;
}
