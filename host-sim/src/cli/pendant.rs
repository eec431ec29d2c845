//! `host-sim pendant`: the run of `train` with the learner on a robot across a link.

use super::args::{TrainArgs, read_key, run_options};
use super::explain::Explain;
use super::teach::{make_teacher, teach};
use crate::link::LinkSpec;
use crate::teacher::TeacherSpec;
use anyhow::{Context, bail};
use clap::Args;
use std::path::PathBuf;

/// The pendant: a link to a robot, and the run to teach it.
#[derive(Args, Debug)]
pub(super) struct PendantArgs {
    /// The link to the robot: tcp:HOST:PORT (e.g. QEMU's serial port), listen:HOST:PORT,
    /// stdio, or a serial device path.
    #[arg(long)]
    link: LinkSpec,
    /// Baud rate for a serial device.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// Inject faults into the link: drop=P,corrupt=P,dup=P,delay=P,delay-ms=MS,seed=S.
    #[arg(long, value_name = "FAULTS")]
    link_faults: Option<crate::faults::Faults>,
    /// The longest wait for the robot's answer before a request is sent again, in
    /// milliseconds. The wait itself adapts to the measured round trip (as TCP's does), from
    /// milliseconds on a fast link up to this after repeated losses.
    #[arg(long, default_value_t = 5_000)]
    timeout_ms: u64,
    /// How many times a request is sent again after a timeout before giving up.
    #[arg(long, default_value_t = 20)]
    retries: u32,
    /// Start the robot over: erase the episodes, instructions and weights it holds (Reset),
    /// then set up this run's world and settings. Without it, a robot that holds teaching is
    /// continued from where it is (its settings must be this run's). Use it to compare with
    /// `train` bit for bit.
    #[arg(long)]
    reset: bool,
    /// If the robot goes away in the middle of the run (it restarted, the link broke), wait
    /// this many seconds for it to come back, then teach on from where it had saved (0: give
    /// up at once). Not with --link stdio.
    #[arg(long, default_value_t = 30, value_name = "SECONDS")]
    reconnect: u64,
    /// Write the results (the table, or the JSON with --json) to this file instead of
    /// standard output (with --link stdio they go to standard error by default).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Tell the robot to end its session when the run is over (a firmware then exits).
    #[arg(long)]
    shutdown: bool,
    /// Authenticate every frame with the pairing key in this file (64 hex digits, e.g. from
    /// `openssl rand -hex 32`); the robot must have the same key.
    #[arg(long, value_name = "FILE")]
    key_file: Option<PathBuf>,
    #[command(flatten)]
    train: TrainArgs,
}

pub(super) fn run(args: &PendantArgs) -> anyhow::Result<()> {
    use crate::pendant::{Connected, Reconnect, RemoteAgent, RobotLink, Start};
    use std::time::Duration;
    // Everything that can be checked is checked before the link is opened: a robot that
    // serves one connection must not be used up by a pendant that then fails on its options.
    let mut opts = run_options(&args.train)?;
    // Refused before the link is opened, as connect would refuse it after.
    RemoteAgent::supports(&opts).map_err(Explain::explain)?;
    let key = args.key_file.as_deref().map(read_key).transpose()?;
    let stdio = args.link == LinkSpec::Stdio;
    if stdio && (args.train.teacher == Some(TeacherSpec::Human) && args.train.replay.is_none()) {
        bail!("--teacher human reads standard input, which --link stdio uses for the robot");
    }
    let (mut teacher, web) = make_teacher(&args.train, &opts)?;
    let mut out: Box<dyn std::io::Write> = match (&args.out, stdio) {
        (Some(path), _) => Box::new(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create --out {}", path.display()))?,
        ),
        (None, true) => Box::new(std::io::stderr()),
        (None, false) => Box::new(std::io::stdout()),
    };
    let timeout = Duration::from_millis(args.timeout_ms);
    let (spec, baud, faults, retries) =
        (args.link.clone(), args.baud, args.link_faults, args.retries);
    let open = move |key: Option<tutelage_core::wire::auth::Key>| {
        let mut link =
            crate::link::open(&spec, baud).map_err(crate::pendant::PendantError::Unreachable)?;
        if let Some(faults) = faults {
            link = Box::new(crate::faults::FaultyLink::new(link, faults));
        }
        // Time lost to answers that do not come is said as it piles up, not only at the
        // episode's end.
        let robot = RobotLink::new(link, timeout, retries)
            .report_stalls(crate::pendant::STALL_EVERY, |stall| eprintln!("{stall}"));
        Ok(match key {
            Some(key) => robot.with_key(key),
            None => robot,
        })
    };
    let robot = open(key.clone()).map_err(Explain::explain)?;
    let start = if args.reset {
        Start::Reset
    } else {
        Start::Continue {
            teachers: teacher.teachers(),
        }
    };
    let (mut agent, found) = RemoteAgent::connect(robot, &opts, start).map_err(Explain::explain)?;
    if let Some(session) = agent.robot().session() {
        eprintln!("authenticated session {session}");
    }
    let Connected {
        episodes, buffered, ..
    } = found;
    match (found.held_teaching(), found.continued) {
        (false, _) => eprintln!("a new robot: teaching it from scratch"),
        (true, true) => eprintln!(
            "the robot holds {episodes} episodes and {buffered} instructions, taught on this \
             run's world and settings: continuing from them (--reset starts over); its learner \
             goes on with the random stream its last reset seeded, --seed {} draws this run's \
             start cells and teacher noise",
            opts.seed
        ),
        (true, false) => eprintln!(
            "--reset: erased the robot's {episodes} episodes, {buffered} instructions and \
             weights"
        ),
    }
    opts.first_episode = usize::try_from(agent.episodes()).unwrap_or(usize::MAX);
    if let Some(web) = &web {
        web.continues(opts.first_episode);
    }
    if args.reconnect > 0 && !stdio {
        agent = agent
            .with_reconnect(Reconnect {
                open: Box::new(move || open(key.clone())),
                within: Duration::from_secs(args.reconnect),
            })
            .with_log(|line| eprintln!("{line}"));
    }
    let result = teach(
        &args.train,
        &opts,
        &mut agent,
        teacher.as_mut(),
        web.as_ref(),
        out.as_mut(),
    );
    let reconnections = agent.reconnections;
    let robot = agent.robot();
    if args.shutdown {
        robot.shutdown().map_err(Explain::explain)?;
    }
    if robot.retransmissions > 0 || robot.errors > 0 || robot.rejected > 0 || reconnections > 0 {
        eprintln!(
            "link: {} retransmissions ({} for answers that came late, {} for lost or garbled \
             frames), {} error answers, {} frames failed authentication, {} reconnections",
            robot.retransmissions,
            robot.late,
            robot.lost(),
            robot.errors,
            robot.rejected,
            reconnections
        );
    }
    result
}
