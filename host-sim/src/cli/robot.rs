//! `host-sim robot`: the robot's learning session on this machine, served over a link.

use super::args::read_key;
use crate::link::LinkSpec;
use crate::world_spec::load_world;
use anyhow::anyhow;
use clap::Args;
use std::path::PathBuf;
use tutelage_core::Hyper;

/// Where the robot listens and what it starts with.
#[derive(Args, Debug)]
pub(super) struct RobotArgs {
    /// The link: stdio, tcp:HOST:PORT, listen:HOST:PORT (port 0: any free port) or a serial
    /// device path. On listen: it serves one pendant after another until one sends Shutdown,
    /// answers a pendant that connects while it serves another at once that it is busy, and
    /// drops a connection that sends no frame within 10 s or nothing for --idle-timeout.
    #[arg(long)]
    link: LinkSpec,
    /// On listen: drop a pendant's connection after this many seconds without a byte from it
    /// (and one that sends no frame within 10 s or this, whichever is shorter), so that a
    /// silent client cannot hold the robot; 0: never.
    #[arg(long, default_value_t = 600, value_name = "SECONDS")]
    idle_timeout: u64,
    /// With listen: serve one connection only, then exit.
    #[arg(long)]
    once: bool,
    /// Baud rate for a serial device.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// The world the robot starts with (the pendant may load another).
    #[arg(long, default_value = "builtin:1")]
    world: String,
    /// Seed of the learner's random stream until the pendant resets it.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Keep the robot's snapshots in this file (created if missing): it is restored at start
    /// and saved after every episode and every change between episodes, as the firmware does.
    /// A file that is neither a robot's flash nor erased is refused and left as it is.
    #[arg(long)]
    flash: Option<std::path::PathBuf>,
    /// Erase the --flash file first: everything the robot learnt is lost, and it starts new.
    #[arg(long, requires = "flash")]
    flash_reset: bool,
    /// For tests of what survives a power cut: the process dies, without saving or answering,
    /// after answering this many frames.
    #[arg(long, hide = true, value_name = "FRAMES")]
    crash_after_frames: Option<u64>,
    /// Accept only frames authenticated with the pairing key in this file (64 hex digits);
    /// needs --flash, where the robot keeps its session numbers so that they never repeat.
    #[arg(long, value_name = "FILE", requires = "flash")]
    key_file: Option<PathBuf>,
}

pub(super) fn run(args: &RobotArgs) -> anyhow::Result<()> {
    use crate::robot;
    let key = args.key_file.as_deref().map(read_key).transpose()?;
    let host = load_world(&args.world)?;
    let grid = tutelage_core::Grid::with_features(
        host.rows(),
        host.cols(),
        *host.features(),
        host.kinds(),
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", args.world))?;
    let mut session = Box::new(robot::HostSession::new(grid, Hyper::PAPER, args.seed));
    let mut store = match &args.flash {
        Some(path) => {
            let (store, said) =
                robot::open_flash(path, &mut session, args.flash_reset).map_err(|e| match e {
                    robot::RobotError::Flash(e @ crate::flash::FlashError::InUse { .. }) => {
                        anyhow::Error::new(e)
                    }
                    e => {
                        let e = anyhow::Error::new(e);
                        anyhow!("{e:#}; to start a new robot, delete the file or use --flash-reset")
                    }
                })?;
            for line in said {
                eprintln!("{line}");
            }
            Some(store)
        }
        None => None,
    };
    if let Some(key) = key.clone() {
        session.require_key(key);
    }
    let mut volatile = tutelage_core::Volatile;
    let mut cut;
    let persist: &mut dyn tutelage_core::Persist<_, _> =
        match (args.crash_after_frames, store.as_mut()) {
            (Some(frames), store) => {
                cut = robot::PowerCut { frames, store };
                &mut cut
            }
            (None, Some(store)) => store,
            (None, None) => &mut volatile,
        };
    let frames = match &args.link {
        LinkSpec::Listen(addr) if !args.once => {
            let listener = crate::link::Listener::bind(addr)?;
            let patience = match args.idle_timeout {
                0 => robot::Patience {
                    idle: None,
                    ..robot::Patience::LISTENING
                },
                secs => robot::Patience::idle(std::time::Duration::from_secs(secs)),
            };
            robot::serve_listener(listener, &mut session, persist, key, patience, |l| {
                eprintln!("{l}")
            })?
        }
        spec => {
            let mut link = crate::link::open(spec, args.baud)?;
            robot::serve_with(link.as_mut(), &mut session, persist)?.frames
        }
    };
    eprintln!(
        "stopped after {frames} frames; {} episodes, weights {:?}",
        session.episodes(),
        session.learner().weights()
    );
    Ok(())
}
