//! Runs, sweeps, shards and merges end to end (small sizes).

use host_sim::HostGrid;
use host_sim::experiment::output::{Existing, Found, Other, Output, PARTIAL};
use host_sim::experiment::shard::{Shard, ShardError, merge};
use host_sim::experiment::sweep::{Curve, Sweep};
use host_sim::experiment::{
    Exec, ExperimentError, experiment, experiment_into, run_one, run_sweep,
};
use host_sim::run::{RunOptions, run};
use host_sim::teacher::{SimTeacher, Strategy, TeacherSpec};
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tutelage-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn small_sweep() -> Sweep {
    let mut noisy = Curve::new("x", "noisy ranked", "ranked-advantage", 0.5);
    noisy.noise = 0.2;
    let mut tall = Curve::new("y", "3x4 mix", "mix:action=0.2,path-cost=0.8", 0.9);
    let world = std::env::temp_dir().join(format!("tutelage-3x4-{}.txt", std::process::id()));
    std::fs::write(&world, "0000\n0100\n0004\n").unwrap();
    tall.world = world.display().to_string();
    Sweep {
        seeds: 3,
        episodes: 3,
        curves: vec![
            Curve::new("x", "path-cost", "path-cost", 0.9),
            noisy,
            Curve::new("x", "policy", "policy-ranked-advantage", 0.99),
            tall,
        ],
    }
}

#[test]
fn a_run_is_fixed_by_its_seed() {
    let grid = HostGrid::builtin(1).unwrap();
    let mut o = RunOptions::paper(grid);
    o.episodes = 4;
    let spec: TeacherSpec = "mix:action=0.3,path-cost=0.7".parse().unwrap();
    let go = |o: &RunOptions| {
        let mut t = SimTeacher::new(&o.grid, spec.clone(), 0.1, false).unwrap();
        run(o, &mut t, |_| {}).unwrap()
    };
    let a = go(&o);
    assert_eq!(a, go(&o));
    assert_eq!(a.episodes.len(), 4);
    for e in &a.episodes {
        assert!(e.steps >= 1 && e.steps <= 100);
        // An episode ends early only on the goal.
        if e.steps < 100 {
            assert!(e.reached_goal, "{e:?}");
        }
        assert!(e.instructions + e.scores <= e.asked);
        assert!((0.0..=1.0).contains(&e.epic));
    }
    o.seed = 1;
    assert_ne!(a, go(&o));
}

#[test]
fn path_cost_teacher_reaches_the_reference_anchor() {
    // The reference's behaviour when run (docs/model.md, "What the reference does when run"):
    // panel B, gamma 0.9 -> goal success 1.00, violations 0.60 at episode 100 for every seed.
    // Checked here on one seed, 100 episodes (fast: scores only).
    let mut o = RunOptions::paper(HostGrid::builtin(1).unwrap());
    o.seed = 3;
    let mut t =
        SimTeacher::new(&o.grid, TeacherSpec::Single(Strategy::PathCost), 0.0, false).unwrap();
    let out = run(&o, &mut t, |_| {}).unwrap();
    let last = out.episodes.last().unwrap();
    assert_eq!(last.goal_success, 1.0);
    assert!((last.violations - 0.6).abs() < 1e-6, "{}", last.violations);
    assert_eq!(last.instructions, 0);
}

#[test]
fn request_feedback_asks_only_while_the_policy_is_not_good() {
    let mut o = RunOptions::paper(HostGrid::builtin(1).unwrap());
    o.episodes = 30;
    o.request_feedback = true;
    let out = run(&o, &mut t_for(&o), |_| {}).unwrap();
    let steps: usize = out.episodes.iter().map(|e| e.steps).sum();
    let asked: usize = out.episodes.iter().map(|e| e.asked).sum();
    // On world 1 the path-cost teacher gets goal success to 1 but never violations to 0.02
    // (docs/results.md), so the learner asks on every step.
    assert_eq!(asked, steps);

    // A corridor whose policy is perfect once the action teacher has instructed every cell:
    // the learner never asks.
    let mut o = RunOptions::paper(HostGrid::parse("0004").unwrap());
    o.episodes = 3;
    o.request_feedback = true;
    let action = |o: &RunOptions| {
        SimTeacher::new(&o.grid, TeacherSpec::Single(Strategy::Action), 0.0, false).unwrap()
    };
    o.prepopulate = true;
    let out = run(&o, &mut action(&o), |_| {}).unwrap();
    assert_eq!(out.prepopulated, 4);
    for e in &out.episodes {
        assert_eq!((e.goal_success, e.violations), (1.0, 0.0), "{e:?}");
        assert_eq!((e.asked, e.instructions), (0, 0), "{e:?}");
    }
    // Without the prepopulation it asks until its policy is good, then stops.
    o.prepopulate = false;
    o.episodes = 40;
    let out = run(&o, &mut action(&o), |_| {}).unwrap();
    assert!(out.episodes[0].asked > 0);
    let good = out
        .episodes
        .iter()
        .position(|e| e.goal_success == 1.0 && e.violations <= 0.02)
        .expect("the action teacher teaches the corridor within 40 episodes");
    assert!(
        good + 10 < out.episodes.len(),
        "good only after episode {good}"
    );
    for e in &out.episodes[good + 1..] {
        assert_eq!(e.asked, 0, "{e:?}");
    }
}

#[test]
fn prepopulate_instructs_every_cell_before_the_first_episode() {
    let mut o = RunOptions::paper(HostGrid::parse("0000\n0100\n0004").unwrap());
    o.episodes = 1;
    o.prepopulate = true;
    o.hyper =
        tutelage_core::Hyper::new(*o.hyper.plan(), o.hyper.alpha(), 5, o.hyper.batch()).unwrap();
    let out = run(&o, &mut t_for(&o), |_| {}).unwrap();
    assert_eq!(out.prepopulated, 12);
    assert!(out.episodes[0].nll > 0.0);
}

fn t_for(o: &RunOptions) -> SimTeacher {
    SimTeacher::new(&o.grid, TeacherSpec::Single(Strategy::PathCost), 0.0, false).unwrap()
}

#[test]
fn sweeps_do_not_depend_on_threads() {
    let s = small_sweep();
    let quiet = |threads| Exec {
        threads,
        quiet: true,
        lockstep: false,
    };
    let one = run_sweep(&s, Shard::WHOLE, quiet(1)).unwrap();
    let two = run_sweep(&s, Shard::WHOLE, quiet(2)).unwrap();
    assert_eq!(one, two);
    // In lock step, the solves batched: the same bits.
    for threads in [1, 2] {
        let batched = Exec {
            lockstep: true,
            ..quiet(threads)
        };
        assert_eq!(run_sweep(&s, Shard::WHOLE, batched).unwrap(), one);
    }
    assert_eq!(one.len(), 12);
    assert!(one.iter().all(|r| r.episodes.len() == 3));
}

#[test]
fn lock_step_batches_of_large_grids_keep_every_bit() {
    // 81 cells: more than a small batch holds, so the runs share large batches.
    let mut curves = Vec::new();
    for (label, teacher) in [("a", "mix:action=0.5,path-cost=0.5"), ("b", "path-cost")] {
        let mut c = Curve::new("x", label, teacher, 0.9);
        c.world = "random:9x9:4".into();
        curves.push(c);
    }
    let s = Sweep {
        seeds: 3,
        episodes: 2,
        curves,
    };
    let exec = |lockstep| Exec {
        threads: 1,
        quiet: true,
        lockstep,
    };
    let plain = run_sweep(&s, Shard::WHOLE, exec(false)).unwrap();
    let (batched, _) = host_sim::lockstep::counts();
    assert_eq!(run_sweep(&s, Shard::WHOLE, exec(true)).unwrap(), plain);
    // The solves were batched (counts only grow, whatever other tests do).
    assert!(host_sim::lockstep::counts().0 > batched + 1000);
    assert_eq!(plain.len(), 6);
}

#[test]
fn shards_merge_into_the_unsharded_result() {
    let s = small_sweep();
    let exec = Exec {
        threads: 2,
        quiet: true,
        lockstep: false,
    };
    let whole = tmp("whole");
    experiment(&s, Shard::WHOLE, exec, &whole).unwrap().unwrap();
    let parts: Vec<PathBuf> = (1..=3)
        .map(|k| {
            let d = tmp(&format!("shard{k}"));
            assert!(
                experiment(&s, Shard { k, n: 3 }, exec, &d)
                    .unwrap()
                    .is_none()
            );
            d
        })
        .collect();
    let merged = tmp("merged");
    let refs: Vec<&std::path::Path> = parts.iter().map(PathBuf::as_path).collect();
    merge(&refs, &merged).unwrap();
    for f in [
        "summary.json",
        "runs.csv",
        "manifest.json",
        "panel-x.svg",
        "panel-y.svg",
    ] {
        let a = std::fs::read(whole.join(f)).unwrap();
        let b = std::fs::read(merged.join(f)).unwrap();
        assert!(a == b, "{f} differs");
    }
    // The summary has the shape.
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(whole.join("summary.json")).unwrap()).unwrap();
    let c = &v.as_array().unwrap()[0];
    for k in ["panel", "label", "teacher", "gamma", "seeds", "episodes"] {
        assert!(c.get(k).is_some(), "{k}");
    }
    assert_eq!(c["goal_success"]["mean"].as_array().unwrap().len(), 3);
    assert_eq!(c["violations"]["std"].as_array().unwrap().len(), 3);
    // A missing or repeated shard is refused.
    let e = merge(&refs[..2], &tmp("m2")).unwrap_err();
    assert!(
        matches!(&e, ExperimentError::Shard(ShardError::Missing { missing, n: 3 }) if missing == &[3]),
        "{e}"
    );
    assert!(e.to_string().contains("shards missing: 3/3"), "{e}");
    let e = merge(&[refs[0], refs[0]], &tmp("m3")).unwrap_err();
    assert!(
        matches!(
            e,
            ExperimentError::Shard(ShardError::Twice { k: 1, n: 3, .. })
        ),
        "{e}"
    );
    assert!(e.to_string().contains("given twice"), "{e}");
    // The plot has a legend and axis labels.
    let svg = std::fs::read_to_string(whole.join("panel-x.svg")).unwrap();
    for text in ["noisy ranked", "episode", "goal success", "violations"] {
        assert!(svg.contains(text), "{text}");
    }
}

/// The bytes of every output file of `dir`, by name.
fn outputs(dir: &std::path::Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().into_string().unwrap(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect()
}

/// A sweep interrupted after some runs (and in the middle of writing one) goes on, with the
/// same command, from the runs it had written, to the very bytes of an uninterrupted sweep.
#[test]
fn an_interrupted_sweep_goes_on_to_the_same_bytes() {
    let s = small_sweep();
    let exec = Exec {
        threads: 2,
        quiet: true,
        lockstep: false,
    };
    let whole = tmp("uninterrupted");
    experiment(&s, Shard::WHOLE, exec, &whole).unwrap().unwrap();
    let want = outputs(&whole);
    assert!(!want.contains_key(PARTIAL), "{:?}", want.keys());

    // Three runs ended, in the order they ended, then the process died while it wrote a
    // fourth: its rows cut in the middle of a line.
    let dir = tmp("interrupted");
    let (out, found) = Output::open(&dir, &s, Shard::WHOLE, Existing::Resume).unwrap();
    assert_eq!(found, Found::New);
    for i in [7, 0, 5] {
        let (curve, seed) = s.run_at(i);
        out.record(&run_one(&s, curve, seed).unwrap()).unwrap();
    }
    drop(out);
    let (curve, seed) = s.run_at(9);
    let mut rows = Vec::new();
    host_sim::experiment::shard::write_rows(&mut rows, &[run_one(&s, curve, seed).unwrap()])
        .unwrap();
    let mut partial = std::fs::read(dir.join(PARTIAL)).unwrap();
    partial.extend_from_slice(&rows[..rows.len() / 2 + 3]);
    std::fs::write(dir.join(PARTIAL), &partial).unwrap();
    assert!(!dir.join("runs.csv").exists());

    let (out, found) = Output::open(&dir, &s, Shard::WHOLE, Existing::Resume).unwrap();
    assert_eq!(found, Found::Resumed { done: 3, runs: 12 });
    experiment_into(&s, Shard::WHOLE, exec, out)
        .unwrap()
        .unwrap();
    assert_eq!(outputs(&dir), want, "the outputs differ");

    // Once more on the finished folder: nothing runs, the same bytes.
    let (out, found) = Output::open(&dir, &s, Shard::WHOLE, Existing::Resume).unwrap();
    assert_eq!(found, Found::Resumed { done: 12, runs: 12 });
    experiment_into(&s, Shard::WHOLE, exec, out)
        .unwrap()
        .unwrap();
    assert_eq!(outputs(&dir), want);

    // A shard goes on the same way.
    let third = Shard { k: 2, n: 3 };
    let shard_whole = tmp("shard-uninterrupted");
    experiment(&s, third, exec, &shard_whole).unwrap();
    let shard_dir = tmp("shard-interrupted");
    let (out, _) = Output::open(&shard_dir, &s, third, Existing::Resume).unwrap();
    let (curve, seed) = s.run_at(4);
    out.record(&run_one(&s, curve, seed).unwrap()).unwrap();
    drop(out);
    let (out, found) = Output::open(&shard_dir, &s, third, Existing::Resume).unwrap();
    assert_eq!(found, Found::Resumed { done: 1, runs: 4 });
    experiment_into(&s, third, exec, out).unwrap();
    assert_eq!(outputs(&shard_dir), outputs(&shard_whole));
}

/// A `runs.partial.csv` whose rows name a run the sweep does not have (a damaged file, a
/// curve number near `usize::MAX`) is a clear error when the sweep goes on, not a panic.
#[test]
fn a_partial_file_naming_runs_of_no_sweep_is_an_error() {
    let s = small_sweep();
    let dir = tmp("damaged-partial");
    let (out, _) = Output::open(&dir, &s, Shard::WHOLE, Existing::Resume).unwrap();
    out.record(&run_one(&s, 0, 1).unwrap()).unwrap();
    drop(out);
    let text = std::fs::read_to_string(dir.join(PARTIAL)).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("curve,"), "{header}");
    for curve in [u64::MAX.to_string(), s.curves.len().to_string()] {
        let damaged: String = std::iter::once(header.to_string())
            .chain(lines.clone().map(|l| {
                let (_, rest) = l.split_once(',').unwrap();
                format!("{curve},{rest}")
            }))
            .map(|l| l + "\n")
            .collect();
        std::fs::write(dir.join(PARTIAL), damaged).unwrap();
        let e = Output::open(&dir, &s, Shard::WHOLE, Existing::Resume)
            .err()
            .expect("refused");
        assert!(
            matches!(&e, ShardError::NotTheShards { curve: c, seed: 1, .. } if c.to_string() == curve),
            "{e}"
        );
    }
}

/// An output folder that holds another sweep's results (or another shard's, another build's,
/// or outputs without a manifest) is refused before anything runs; with `Existing::Replace`
/// its outputs, and only they, are removed first.
#[test]
fn a_folder_with_other_results_is_refused_unless_replaced() {
    let s = small_sweep();
    let exec = Exec {
        threads: 2,
        quiet: true,
        lockstep: false,
    };
    let dir = tmp("other-results");
    experiment(&s, Shard::WHOLE, exec, &dir).unwrap().unwrap();
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    let before = outputs(&dir);
    let refused = |sweep: &Sweep, shard: Shard| {
        let e = Output::open(&dir, sweep, shard, Existing::Resume)
            .err()
            .expect("refused");
        assert_eq!(outputs(&dir), before, "a refusal changes nothing");
        assert!(
            e.to_string()
                .starts_with(&format!("{} holds ", dir.display())),
            "{e}"
        );
        match e {
            ShardError::OtherResults { other, .. } => other,
            e => panic!("{e}"),
        }
    };
    let fewer = Sweep {
        seeds: 2,
        ..s.clone()
    };
    assert_eq!(
        refused(&fewer, Shard::WHOLE),
        Other::Sweep("3 seeds there, 2 here".into())
    );
    let mut other_panel = s.clone();
    other_panel.curves.truncate(1);
    other_panel.curves[0].panel = "z".into();
    assert_eq!(
        refused(&other_panel, Shard::WHOLE),
        Other::Sweep("panels x, y there, z here".into())
    );
    let e = refused(&s, Shard { k: 1, n: 2 });
    assert_eq!(
        e.to_string(),
        "the results of this whole sweep, not of shard 1/2"
    );
    // Another build's runs are not gone on from.
    let other_build = host_sim::experiment::shard::Build {
        version: "0.0.1".into(),
        commit: "0123456789ab".into(),
    };
    let e = Output::open_as(&dir, &s, Shard::WHOLE, other_build, Existing::Resume)
        .err()
        .expect("refused");
    assert!(
        matches!(
            e,
            ShardError::OtherResults {
                other: Other::Build(_),
                ..
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string().contains("made by host-sim 0.1.0 (commit"),
        "{e}"
    );

    // Replaced: the other sweep's outputs go (an old plot must not stay beside new results),
    // other files stay.
    let (out, found) = Output::open(&dir, &other_panel, Shard::WHOLE, Existing::Replace).unwrap();
    let removed = [
        "manifest.json",
        "panel-x.svg",
        "panel-y.svg",
        "runs.csv",
        "summary.json",
    ];
    assert_eq!(
        found,
        Found::Replaced {
            removed: removed.map(String::from).to_vec()
        }
    );
    experiment_into(&other_panel, Shard::WHOLE, exec, out)
        .unwrap()
        .unwrap();
    let names: Vec<String> = outputs(&dir).into_keys().collect();
    assert_eq!(
        names,
        [
            "manifest.json",
            "notes.txt",
            "panel-z.svg",
            "runs.csv",
            "summary.json"
        ]
    );

    // Outputs without a manifest are no sweep's: refused too.
    let stray = tmp("stray-plot");
    std::fs::create_dir_all(&stray).unwrap();
    std::fs::write(stray.join("panel-a.svg"), "<svg/>").unwrap();
    let e = Output::open(&stray, &s, Shard::WHOLE, Existing::Resume)
        .err()
        .expect("refused");
    assert!(
        matches!(
            e,
            ShardError::OtherResults {
                other: Other::NoManifest,
                ..
            }
        ),
        "{e}"
    );
    // A folder of other files only is used as it is.
    let notes = tmp("notes-only");
    std::fs::create_dir_all(&notes).unwrap();
    std::fs::write(notes.join("README"), "mine").unwrap();
    let (_, found) = Output::open(&notes, &s, Shard::WHOLE, Existing::Resume).unwrap();
    assert_eq!(found, Found::New);
}

/// A teacher that instructs the path-cost teacher's best action on every step and records
/// each step's `(episode, state, announced)`.
struct Recorder {
    best: host_sim::teacher::path_cost::PathCosts,
    seen: Vec<(usize, usize, tutelage_core::Action)>,
}

impl host_sim::teacher::Teach for Recorder {
    fn reply(
        &mut self,
        view: &host_sim::teacher::View<'_>,
        _rng: &mut rand_xorshift::XorShiftRng,
    ) -> Result<host_sim::teacher::Reply, host_sim::teacher::TeachError> {
        self.seen.push((view.episode, view.state, view.announced));
        Ok(host_sim::teacher::Reply::Give(
            host_sim::teacher::Feedback::instruct(self.best.best_action(view.state)),
        ))
    }
}

#[test]
fn an_agent_that_follows_instructions_goes_where_it_is_told() {
    let grid = HostGrid::builtin(1).unwrap();
    let mut o = RunOptions::paper(grid);
    o.episodes = 3;
    let walk = |follow: bool| {
        let mut o = o.clone();
        o.follow_instructions = follow;
        let mut t = Recorder {
            best: host_sim::teacher::path_cost::PathCosts::new(&grid),
            seen: Vec::new(),
        };
        let out = run(&o, &mut t, |_| {}).unwrap();
        (out, t.seen)
    };
    for follow in [false, true] {
        let (out, seen) = walk(follow);
        let best = host_sim::teacher::path_cost::PathCosts::new(&grid);
        for pair in seen.windows(2) {
            let ((e0, s0, a0), (e1, s1, _)) = (pair[0], pair[1]);
            if e0 == e1 {
                // Within an episode, the next state is where the action taken leads.
                let taken = if follow { best.best_action(s0) } else { a0 };
                assert_eq!(s1, grid.next(s0, taken), "follow {follow}: {pair:?}");
            }
        }
        if follow {
            // Told the best action on every step, it walks the best path to the goal at once.
            for e in &out.episodes {
                assert!(e.reached_goal && e.steps < 100, "{e:?}");
            }
        }
    }
    // Following changes only where the agent goes: same options otherwise, different runs.
    assert_ne!(walk(false).0, walk(true).0);
}

#[test]
fn a_trace_of_decay_zero_keeps_every_bit_and_a_real_one_changes_the_run() {
    use tutelage_core::Trace;
    let grid = HostGrid::builtin(1).unwrap();
    let mut o = RunOptions::paper(grid);
    o.episodes = 3;
    let try_run = |trace: Trace| {
        let mut o = o.clone();
        o.trace = trace;
        let mut t = SimTeacher::new(&o.grid, "path-cost".parse().unwrap(), 0.0, false).unwrap();
        run(&o, &mut t, |_| {})
    };
    let go = |trace: Trace| try_run(trace).unwrap();
    let plain = go(Trace::OFF);
    assert_eq!(go(Trace::new(0.0, 16).unwrap()), plain);
    // A decay over a trace of one step would be the plain run: a run refuses it as an option
    // that does nothing.
    assert!(matches!(
        try_run(Trace::new(0.9, 1).unwrap()),
        Err(host_sim::run::RunError::TraceTooShort { .. })
    ));
    assert_ne!(go(Trace::new(0.9, 8).unwrap()), plain);
}

#[test]
fn two_teachers_of_one_norm_teach_what_one_does_and_each_gets_a_fit() {
    let grid = HostGrid::builtin(1).unwrap();
    let mut o = RunOptions::paper(grid);
    o.episodes = 3;
    let go = |spec: &str| {
        let mut t =
            host_sim::teacher::simulated(&o.grid, spec.parse().unwrap(), 0.0, false).unwrap();
        run(&o, t.as_mut(), |_| {}).unwrap()
    };
    let one = go("path-cost");
    let two = go("disagree:blue+orange+yellow/blue+orange+yellow:path-cost");
    for (a, b) in one.episodes.iter().zip(&two.episodes) {
        // The learner hears the same answers, whoever gives them.
        let without_fits = host_sim::run::EpisodeRecord {
            fits: Vec::new(),
            fits_apart: None,
            ..b.clone()
        };
        assert_eq!(*a, without_fits);
        assert!(a.fits.is_empty() && a.fits_apart.is_none());
        // Each fit heard every other answer: neither is the learner.
        assert_eq!(b.fits.len(), 2);
        assert!(b.fits.iter().all(|f| *f != b.weights), "{b:?}");
        assert!(
            b.fits_apart.is_some_and(|x| (0.0..=1.0).contains(&x)),
            "{b:?}"
        );
    }
    // Teachers of different norms give other answers: another run.
    let differ = go("disagree:orange/blue+yellow:path-cost");
    assert_ne!(differ.episodes[0].weights, two.episodes[0].weights);
}
