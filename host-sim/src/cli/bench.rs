//! `host-sim bench`: the library's timing set, printed as a table or JSON.

use clap::Args;

/// What `bench` prints.
#[derive(Args, Debug)]
pub(super) struct BenchArgs {
    /// Print {"solve_grad_ns": .., "instruction_update_ns": .., "evaluative_update_ns": ..,
    /// "evaluative_update_large_w_ns": .., "run_ms": .., "run_episodes": .., "cells": ..,
    /// "horizon": .., "kernel": ..} instead of a table.
    #[arg(long)]
    json: bool,
    /// Smoke-test sizes (a few repeats, a 2-episode run): finishes in moments, numbers not
    /// comparable.
    #[arg(long)]
    quick: bool,
    /// Instead, how the cost grows: a solve with gradients and an instruction update on 5x10,
    /// 16x16 and 32x32 grids at H 50 and 100.
    #[arg(long)]
    growth: bool,
}

pub(super) fn run(args: &BenchArgs) -> anyhow::Result<()> {
    if args.growth {
        let rows = crate::bench::growth(args.quick)?;
        if args.json {
            println!("{}", serde_json::to_string(&rows)?);
        } else {
            print!("{}", crate::bench::growth_table(&rows));
        }
        return Ok(());
    }
    let r = crate::bench::bench(args.quick)?;
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        // The library says what the small sizes mean; only here is the flag that chose them.
        let caveat = args
            .quick
            .then(|| format!("--quick: {}", crate::bench::QUICK_CAVEAT));
        print!("{}", crate::bench::table(&r, caveat.as_deref()));
    }
    Ok(())
}
