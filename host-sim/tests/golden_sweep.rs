//! A small sweep whose summary is committed (tests/golden/): any change of the bits a run
//! produces shows up here as a diff to review, not silently in the next long run.
//!
//! Runs are chaotic: a change in the last bit of one operation (a rounding in the planner, a
//! new kernel) can move a seed's whole learning curve, so this file changes with any such
//! change even when the science does not. When it does, and the change is meant, regenerate it
//! with
//!
//! ```sh
//! cargo run -p host-sim --release -- experiment --panel b --seeds 3 --episodes 20 \
//!     --quiet --replace --out /tmp/golden && cp /tmp/golden/summary.json \
//!     host-sim/tests/golden/panel-b-3-seeds-20-episodes.summary.json
//! ```
//!
//! and say in the commit which change moved the bits and how far (docs/results.md).

mod common;

use common::{Temp, succeeds};

#[test]
fn panel_b_at_3_seeds_and_20_episodes_gives_the_committed_summary() {
    let out = Temp::new("golden-sweep", None);
    succeeds(&[
        "experiment",
        "--panel",
        "b",
        "--seeds",
        "3",
        "--episodes",
        "20",
        "--quiet",
        "--out",
        out.arg(),
    ]);
    let got = std::fs::read_to_string(out.0.join("summary.json")).unwrap();
    let want = include_str!("golden/panel-b-3-seeds-20-episodes.summary.json");
    if got != want {
        let at = got
            .lines()
            .zip(want.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(0);
        panic!(
            "summary.json differs from the committed one from line {} on:\n  now:       {}\n  committed: {}\n\
             (see this file's docs for how to review and regenerate it)",
            at + 1,
            got.lines().nth(at).unwrap_or(""),
            want.lines().nth(at).unwrap_or("")
        );
    }
}
