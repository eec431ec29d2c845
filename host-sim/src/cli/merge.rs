//! `host-sim merge`: the outputs of `experiment --shard K/N` runs as one summary and plots.

use super::explain::Explain;
use clap::Args;
use std::path::{Path, PathBuf};

/// Options of `merge`.
#[derive(Args, Debug)]
pub(super) struct MergeArgs {
    /// The shard output folders.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Where the merged runs.csv, summary.json and plots go.
    #[arg(long, default_value = "results")]
    out: PathBuf,
}

pub(super) fn run(args: &MergeArgs) -> anyhow::Result<()> {
    let dirs: Vec<&Path> = args.dirs.iter().map(PathBuf::as_path).collect();
    let (sweep, report) =
        crate::experiment::shard::merge(&dirs, &args.out).map_err(Explain::explain)?;
    print!("{}", report.text());
    println!(
        "\nmerged {} runs from {} folders into {}",
        sweep.runs(),
        dirs.len(),
        args.out.display()
    );
    Ok(())
}
