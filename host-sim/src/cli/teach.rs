//! What `train` and `pendant` share: the teacher the flags name, and the run printed row by
//! row (or as JSON at the end).

use super::args::TrainArgs;
use super::explain::Explain;
use crate::run::{self, RunOptions};
use crate::teacher::human::{Human, Replay, check_drawable};
use crate::teacher::{self, Teach, TeacherSpec};
use anyhow::{Context, bail};

/// The teacher `args` name for the run `opts`: checked (and, for a human, its log created;
/// for the web teacher, its page served) before anything else happens. The web teacher comes
/// with its server, which [`teach`] shows the run to.
pub(super) fn make_teacher(
    args: &TrainArgs,
    opts: &RunOptions,
) -> anyhow::Result<(Box<dyn Teach>, Option<crate::web::Web>)> {
    teacher::check_noise(args.teacher_noise).map_err(Explain::explain)?;
    let spec: TeacherSpec = match (&args.teacher, &args.replay) {
        (Some(t), _) => t.clone(),
        (None, Some(_)) => TeacherSpec::Human,
        (None, None) => bail!("--teacher is required (e.g. --teacher path-cost; see --help)"),
    };
    let human = spec == TeacherSpec::Human;
    if !spec.is_person() && (args.log.is_some() || args.replay.is_some()) {
        bail!("--log and --replay are for the human teacher (--teacher human or web)");
    }
    if spec.is_person() && args.teacher_noise > 0.0 {
        bail!("--teacher-noise applies to simulated teachers, not to a human");
    }
    if args.compat_state_index && !spec.reads_state_index() {
        bail!(
            "--compat-state-index changes only {}: it does nothing to --teacher {spec}",
            teacher::COMPAT_TEACHERS
        );
    }
    if spec != TeacherSpec::Web && (args.web.listen.is_some() || args.web.open) {
        bail!("--listen and --open are for the web teacher (--teacher web)");
    }
    if spec == TeacherSpec::Web && args.replay.is_some() {
        bail!("a web session replays with --teacher human --replay FILE");
    }
    let mut web = None;
    let teacher: Box<dyn Teach> = if let Some(path) = &args.replay {
        Box::new(Replay::open(path, &opts.header()).map_err(Explain::explain)?)
    } else if spec == TeacherSpec::Web {
        let (server, teacher) = web_pendant(args, opts)?;
        web = Some(server);
        Box::new(teacher)
    } else if human {
        check_drawable(&opts.grid)?;
        Box::new(Human::new(
            std::io::stdin().lock(),
            std::io::stderr(),
            args.log.as_deref(),
            &opts.header(),
        )?)
    } else {
        teacher::simulated(
            &opts.grid,
            spec.clone(),
            args.teacher_noise,
            args.compat_state_index,
        )
        .map_err(Explain::explain)?
    };
    Ok((teacher, web))
}

/// Runs `opts` with `agent` and `teacher`, writing per-episode rows (or the JSON at the end)
/// to `out`; a remote agent's link status goes with each row, or to standard error with
/// `--json`. `web`'s page is shown every step, and told when the run ends.
pub(super) fn teach<A>(
    args: &TrainArgs,
    opts: &RunOptions,
    agent: &mut A,
    teacher: &mut dyn Teach,
    web: Option<&crate::web::Web>,
    out: &mut dyn std::io::Write,
) -> anyhow::Result<()>
where
    A: run::Agent,
    A::Error: Explain,
{
    let spec = args.teacher.clone().unwrap_or(TeacherSpec::Human);
    let norms = match &spec {
        TeacherSpec::Disagree { norms, .. } => Some(&norms[..]),
        _ => None,
    };
    if !args.json {
        writeln!(
            out,
            "teacher {spec}, world {}, gamma {}, seed {}",
            args.world, args.learner.plan.gamma, args.seed
        )?;
        writeln!(
            out,
            "{:>4} {:>5} {:>4} {:>6} {:>6} {:>5} {:>6} {:>6} {:>7}  weights (white blue orange yellow green)",
            "ep", "steps", "goal", "succ", "viol", "instr", "scores", "epic", "nll"
        )?;
    }
    let json = args.json;
    let screen = web.map(crate::web::Web::screen);
    let mut written = Ok(());
    let rows = run::OnEpisode(|e: &run::EpisodeRecord, agent: &A| {
        let status = agent.status();
        if json {
            if let Some(status) = status {
                eprintln!(
                    "episode {}: {} steps, {} instructions, {} scores; {status}",
                    e.episode, e.steps, e.instructions, e.scores
                );
            }
        } else if written.is_ok() {
            written = writeln!(
                out,
                "{:>4} {:>5} {:>4} {:>6.2} {:>6.2} {:>5} {:>6} {:>6.3} {:>7.3}  [{}]{}",
                e.episode,
                e.steps,
                if e.reached_goal { "yes" } else { "no" },
                e.goal_success,
                e.violations,
                e.instructions,
                e.scores,
                e.epic,
                e.nll,
                e.weights
                    .iter()
                    .map(|w| format!("{w:.3}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                status.map(|s| format!("  {s}")).unwrap_or_default()
            );
            if let (Some(apart), true) = (e.fits_apart, written.is_ok()) {
                let kind = crate::experiment::report::FeedbackKind::of(&spec);
                written = writeln!(
                    out,
                    "     teachers' fits: {apart:.3} apart (EPIC, the farthest two; taken to \
                     disagree above {:.3}, calibrated for {}); rooms each rates below the floor: {}",
                    kind.apart_above(),
                    kind.name(),
                    teacher::disagree::describe_fits(norms, &e.fits)
                );
            }
        }
    });
    let outcome = run::run_observed(opts, agent, teacher, &mut (rows, screen));
    if let Some(web) = web {
        web.finish(
            outcome
                .as_ref()
                .map_err(|e| e as &(dyn std::error::Error + 'static)),
        );
    }
    let outcome = outcome.map_err(Explain::explain)?;
    written?;
    if json {
        writeln!(out, "{}", serde_json::to_string(&outcome)?)?;
    } else {
        let effort = outcome.effort();
        writeln!(
            out,
            "effort: {} instructions, {} non-zero scores, asked on {} steps{}",
            effort.instructions,
            effort.scores,
            effort.asked,
            if outcome.prepopulated > 0 {
                format!(", plus {} prepopulated instructions", outcome.prepopulated)
            } else {
                String::new()
            }
        )?;
        if outcome.quit {
            writeln!(
                out,
                "session ended by the teacher after {} episodes{}",
                outcome.episodes.len(),
                if outcome.unfinished.is_some() {
                    " and part of another"
                } else {
                    ""
                }
            )?;
        }
    }
    out.flush()?;
    Ok(())
}

/// `--teacher web`: the server (its URL printed, the browser opened if asked) and the teacher
/// it feeds.
fn web_pendant(
    args: &TrainArgs,
    opts: &RunOptions,
) -> anyhow::Result<(crate::web::Web, crate::teacher::web::WebTeacher)> {
    let listen = args
        .web
        .listen
        .as_deref()
        .unwrap_or(crate::web::DEFAULT_LISTEN);
    let web = crate::web::Web::start(listen, opts, args.log.as_deref())
        .with_context(|| format!("--listen {listen}"))?;
    // Created once the page can be served: a busy port leaves an earlier log alone.
    let log = args
        .log
        .as_deref()
        .map(|p| teacher::human::Log::create(p, &opts.header()))
        .transpose()?;
    if !web.is_loopback() {
        eprintln!(
            "warning: the teaching page listens on {}, beyond this machine: anyone who can reach it and has the URL (its token) can teach the robot",
            web.local_addr()
        );
        let authority = web.url().trim_start_matches("http://");
        let host = authority
            .split('/')
            .next()
            .and_then(|a| a.rsplit_once(':'))
            .map_or(authority, |(h, _)| h);
        eprintln!(
            "  on another device, open the URL with this machine's network address in place of {host}"
        );
    }
    eprintln!(
        "teaching page: open {} in a browser (the session is kept here: a reload resumes it; Ctrl-C ends it)",
        web.url()
    );
    if args.web.open {
        match crate::web::open_browser(web.url()) {
            Ok(mut child) => {
                std::thread::spawn(move || {
                    if !child.wait().is_ok_and(|s| s.success()) {
                        eprintln!("no system browser took the URL: open it yourself");
                    }
                });
            }
            Err(e) => eprintln!("cannot start a browser ({e}): open the URL yourself"),
        }
    }
    let teacher = web.teacher(log);
    Ok((web, teacher))
}
