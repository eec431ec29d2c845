//! `host-sim world`: a world printed as a world file.

use crate::world_spec::load_world;
use clap::Args;

/// Options of `world`.
#[derive(Args, Debug)]
pub(super) struct WorldArgs {
    /// `builtin:1`, `builtin:2`, `builtin:3`, `random:RxC:SEED` (e.g. random:16x16:1), or a
    /// world file.
    world: String,
}

pub(super) fn run(args: &WorldArgs) -> anyhow::Result<()> {
    let grid = load_world(&args.world)?;
    println!("{grid}");
    Ok(())
}
