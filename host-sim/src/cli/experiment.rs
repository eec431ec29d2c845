//! `host-sim experiment`, and the default job (no command): sweeps of runs with their
//! summary, plots and the final-episode table.

use super::explain::Explain;
use crate::experiment::output::{Existing, Found, Output};
use crate::experiment::shard::Shard;
use crate::experiment::sweep::{self, Sweep};
use crate::experiment::{self as exp, Exec};
use anyhow::Context;
use clap::Args;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of `experiment`.
#[derive(Args, Debug)]
pub(super) struct ExperimentArgs {
    /// Which panels: a, b, c or all (Figure 1); beyond the paper, follow (panel C with and
    /// without --follow-instructions), systematic (rules that choose the kind of feedback,
    /// beside random mixtures), traces (panels A and B with score traces), disagree (two
    /// teachers with the same or different norms) or size (generated worlds of 5x10, 10x10
    /// and 16x16). Ignored with --config.
    #[arg(long, default_value = "all")]
    panel: String,
    /// A TOML file listing the curves of a custom sweep (docs/sweeps.md explains every key;
    /// docs/examples/noise-sweep.toml is one).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Seeds per curve, 0..N [default: 50, or the config's].
    #[arg(long, allow_negative_numbers = true, value_parser = super::args::parse_seeds)]
    seeds: Option<u64>,
    /// Episodes per run [default: 100, or the config's].
    #[arg(long)]
    episodes: Option<usize>,
    /// Output folder. Each run is written to it as it ends; the same command again goes on
    /// from the runs done (after an interruption) and says so. A folder holding other results
    /// (another sweep, shard or build) is refused before anything runs.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Remove the experiment outputs --out holds (its manifest, runs, summary and plots, of
    /// whatever sweep) and run every run again.
    #[arg(long)]
    replace: bool,
    /// No progress (a bar on a terminal; otherwise a line at least every 30 s and at the end).
    #[arg(long)]
    quiet: bool,
    /// Run only shard K of N (runs i with i mod N = K-1); merge the outputs with `merge`.
    #[arg(long, value_name = "K/N")]
    shard: Option<Shard>,
    /// Worker threads (0: all cores). Results never depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Run the runs in lock step, 16 to a core, their solves batched by the planner's batch
    /// width (with --threads: cores to use). Results never depend on it; it was slower than
    /// without on the machines measured (docs/performance.md, "Round 5").
    #[arg(long)]
    lockstep: bool,
    /// Reproduce the reference's state-indexing bug in the curves whose teachers it changes
    /// (the advantage-based ones; refused if there are none).
    #[arg(long)]
    compat_state_index: bool,
}

fn build_sweep(args: &ExperimentArgs) -> anyhow::Result<Sweep> {
    let mut sweep = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read config {}", path.display()))?;
            Sweep::from_toml(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        }
        None => Sweep {
            seeds: sweep::DEFAULT_SEEDS,
            episodes: sweep::DEFAULT_EPISODES,
            curves: sweep::panels(&args.panel).map_err(Explain::explain)?,
        },
    };
    if let Some(s) = args.seeds {
        sweep.seeds = s;
    }
    if let Some(e) = args.episodes {
        sweep.episodes = e;
    }
    if args.compat_state_index {
        // Only the curves whose teachers it changes: the others would be refused as doing
        // nothing, and are the same runs without it.
        let mut changed = 0;
        for c in &mut sweep.curves {
            if c.teacher_spec().is_ok_and(|t| t.reads_state_index()) {
                c.compat_state_index = true;
                changed += 1;
            }
        }
        if changed == 0 {
            anyhow::bail!(
                "--compat-state-index changes only {}: no curve of this sweep has one",
                crate::teacher::COMPAT_TEACHERS
            );
        }
        if changed < sweep.curves.len() {
            eprintln!(
                "--compat-state-index: changes {changed} of the {} curves (those with \
                 advantage-based teachers); the others run as without it",
                sweep.curves.len()
            );
        }
    }
    sweep.check().map_err(Explain::explain)?;
    Ok(sweep)
}

pub(super) fn run(args: &ExperimentArgs) -> anyhow::Result<()> {
    let sweep = build_sweep(args)?;
    let shard = args.shard.unwrap_or(Shard::WHOLE);
    let exec = Exec {
        threads: args.threads,
        quiet: args.quiet,
        lockstep: args.lockstep,
    };
    let existing = if args.replace {
        Existing::Replace
    } else {
        Existing::Resume
    };
    // Before the first run: a folder that cannot be written, or holds other results, is an
    // error now, not after the sweep.
    let (output, found) = Output::open(&args.out, &sweep, shard, existing)
        .map_err(|e| exp::ExperimentError::from(e).explain())?;
    if let Some(said) = describe(&found, &args.out) {
        eprintln!("{said}");
    }
    let start = Instant::now();
    let summary = exp::experiment_into(&sweep, shard, exec, output).map_err(Explain::explain)?;
    let secs = start.elapsed().as_secs_f64();
    // Runs found done were not run by this command.
    let took = match found {
        exp::output::Found::Resumed { done, runs } if done == runs => {
            format!("(all found done) in {secs:.1} s")
        }
        exp::output::Found::Resumed { done, runs } if done > 0 => {
            format!(
                "({done} found done, {} run now) in {secs:.1} s",
                runs - done
            )
        }
        _ => format!("in {secs:.1} s"),
    };
    match summary {
        Some(report) => {
            print!("{}", report.text());
            println!(
                "\n{} runs {took} by {}; wrote {}",
                sweep.runs(),
                crate::experiment::shard::Build::this(),
                args.out.display()
            );
        }
        None => println!(
            "shard {}/{}: {} of {} runs {took}; wrote {} (combine the shards with `host-sim merge`)",
            shard.k,
            shard.n,
            (0..sweep.runs()).filter(|&i| shard.owns(i)).count(),
            sweep.runs(),
            args.out.display()
        ),
    }
    Ok(())
}

/// The default job: Figure 1, all panels, 50 seeds, 100 episodes, into results/.
pub(super) fn figure() -> anyhow::Result<()> {
    let args = ExperimentArgs {
        panel: "all".into(),
        config: None,
        seeds: None,
        episodes: None,
        out: PathBuf::from("results"),
        replace: false,
        quiet: false,
        shard: None,
        threads: 0,
        lockstep: false,
        compat_state_index: false,
    };
    eprintln!(
        "reproducing the paper's Figure 1 (all panels, {} seeds, {} episodes) into results/; \
         `host-sim --help` lists the other commands",
        sweep::DEFAULT_SEEDS,
        sweep::DEFAULT_EPISODES
    );
    run(&args)
}

/// What to tell the user about the output folder `dir`, found so, if anything.
fn describe(found: &Found, dir: &Path) -> Option<String> {
    let dir = dir.display();
    match found {
        Found::New => None,
        Found::Resumed { done, runs } if done == runs => Some(format!(
            "{dir} holds all {runs} runs of this sweep already: writing its summary again \
             (--replace runs them again)"
        )),
        Found::Resumed { done, runs } => Some(format!(
            "{dir} holds {done} of the {runs} runs of this sweep: going on from them \
             (--replace starts over)"
        )),
        Found::Replaced { removed } if removed.is_empty() => None,
        Found::Replaced { removed } => Some(format!(
            "--replace: removed {} from {dir}",
            removed.join(", ")
        )),
    }
}
