//! `host-sim study`: serve a user study (`--config FILE --out DIR`), write the report of one
//! (`study report DIR`), or take part in one with simulated participants (`study simulate`).

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use std::path::PathBuf;

/// Options of `study`.
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub(super) struct StudyArgs {
    #[command(subcommand)]
    command: Option<StudyCommand>,
    /// The study file (TOML: conditions, assignment, texts, questionnaires; docs/study.md
    /// explains every key, docs/examples/study.toml is one).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The output folder: one folder per participant with their logs. Serving the same
    /// study into it again resumes every participant where their logs end.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Serve on HOST:PORT (port 0 picks a free one) [default: 127.0.0.1:8080]. An address
    /// such as 0.0.0.0:8080 lets participants on other machines reach it.
    #[arg(long, value_name = "ADDR")]
    listen: Option<String>,
    /// Before serving, add these participants (comma-separated codes; those already in --out
    /// are kept as they are) and print their links.
    #[arg(long, value_name = "CODES", value_delimiter = ',')]
    add: Vec<String>,
}

#[derive(Subcommand, Debug)]
enum StudyCommand {
    /// Replay every participant's logs (each must reproduce its learning curve bit for bit)
    /// and write the report into DIR/report: CSV files, SVG plots, report.md.
    Report {
        /// The study's output folder (its --out).
        dir: PathBuf,
    },
    /// Simulated participants taking part in a served study at once, over HTTP as browsers
    /// do: each joins with its own code on the start page, teaches with a simulated teacher
    /// thinking --think-ms before each answer, answers the questionnaires; prints the median
    /// round trip of the answers.
    Simulate {
        /// The study's start page (the URL `study` printed).
        #[arg(long)]
        url: String,
        /// How many participants at once.
        #[arg(long, default_value_t = 8)]
        participants: usize,
        /// Their codes: this, then 01, 02, ...
        #[arg(long, default_value = "S")]
        prefix: String,
        /// Their teacher (one that reads no policy: action, path-cost, advantage, a mix:..).
        #[arg(long, default_value = "mix:action=0.5,path-cost=0.5")]
        teacher: crate::teacher::TeacherSpec,
        /// Think time before each answer, in milliseconds.
        #[arg(long, default_value_t = 300)]
        think_ms: u64,
    },
}

pub(super) fn run(args: &StudyArgs) -> anyhow::Result<()> {
    match &args.command {
        Some(StudyCommand::Report { dir }) => return report(dir),
        Some(StudyCommand::Simulate {
            url,
            participants,
            prefix,
            teacher,
            think_ms,
        }) => return simulate(url, *participants, prefix, teacher, *think_ms),
        None => {}
    }
    let (Some(config), Some(out)) = (&args.config, &args.out) else {
        bail!("study needs --config FILE and --out DIR (or: study report DIR)");
    };
    let text = std::fs::read_to_string(config)
        .with_context(|| format!("--config {}: cannot read it", config.display()))?;
    let study = crate::study::config::Study::from_toml(&text)
        .with_context(|| format!("--config {}", config.display()))?;
    let listen = args.listen.as_deref().unwrap_or(crate::web::DEFAULT_LISTEN);
    let server = crate::study::server::StudyServer::start(study, &text, out, listen)
        .with_context(|| format!("--out {} --listen {listen}", out.display()))?;
    let known: Vec<String> = server.links().into_iter().map(|(code, _)| code).collect();
    for code in args.add.iter().filter(|c| !known.contains(c)) {
        if let Err(e) = server.join(code) {
            bail!("--add {code}: {e}");
        }
    }
    if !server.local_addr().ip().is_loopback() {
        eprintln!(
            "warning: the study listens on {}, beyond this machine: anyone who can reach it and has a link (its token) can take part",
            server.local_addr()
        );
    }
    eprintln!("start page: open {}", server.start_url());
    eprintln!("experimenter page: open {}", server.experimenter_url());
    for (code, link) in server.links() {
        eprintln!("participant {code}: open {link}");
    }
    eprintln!(
        "serving until stopped (Ctrl-C); everything is in {} as it happens",
        out.display()
    );
    loop {
        std::thread::park();
    }
}

fn report(dir: &std::path::Path) -> anyhow::Result<()> {
    let report = crate::study::report::Report::of(dir)
        .with_context(|| format!("study report {}", dir.display()))?;
    let files = report
        .write(&dir.join("report"))
        .with_context(|| format!("study report {}", dir.display()))?;
    print!("{}", report.text());
    for f in files {
        eprintln!("wrote {}", f.display());
    }
    if !report.mismatches().is_empty() {
        bail!(
            "{} log(s) did not reproduce their learning curve (listed above)",
            report.mismatches().len()
        );
    }
    Ok(())
}

fn simulate(
    url: &str,
    participants: usize,
    prefix: &str,
    teacher: &crate::teacher::TeacherSpec,
    think_ms: u64,
) -> anyhow::Result<()> {
    use crate::study::simulate::{Simulated, join_and_take_part};
    use std::time::Duration;
    if teacher.is_person() || teacher.needs_policy() {
        bail!(
            "--teacher {teacher}: a simulated participant needs a simulated teacher that reads no policy"
        );
    }
    let started = std::time::Instant::now();
    let handles: Vec<_> = (1..=participants)
        .map(|i| {
            let sim = Simulated {
                code: format!("{prefix}{i:02}"),
                teacher: teacher.clone(),
                think: Duration::from_millis(think_ms),
                stop_after: None,
                stop_at_questionnaire: false,
                seed: i as u64,
                patience: Duration::from_secs(300),
            };
            let url = url.to_string();
            std::thread::spawn(move || join_and_take_part(&url, &sim))
        })
        .collect();
    let ms = |d: &[Duration]| {
        let mut v: Vec<f64> = d.iter().map(|d| d.as_secs_f64() * 1e3).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let at = |v: &[f64], q: f64| {
        v.get(((v.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    let (mut trips, mut nexts) = (Vec::new(), Vec::new());
    for h in handles {
        let out = h
            .join()
            .map_err(|_| anyhow::anyhow!("a simulated participant panicked"))?
            .context("a simulated participant")?;
        let (rt, next) = (ms(&out.round_trips), ms(&out.next_question));
        println!(
            "{}: {} answers, {} questionnaires, median round trip {:.2} ms, median to the next question {:.1} ms",
            out.code,
            out.answers,
            out.questionnaires,
            at(&rt, 0.5),
            at(&next, 0.5)
        );
        trips.extend(out.round_trips);
        nexts.extend(out.next_question);
    }
    let (trips, nexts) = (ms(&trips), ms(&nexts));
    println!(
        "{participants} participants, {} answers in {:.1} s: round trip median {:.2} ms (90th percentile {:.2}, max {:.2}); answer to next question median {:.1} ms (90th percentile {:.1}, max {:.1})",
        trips.len(),
        started.elapsed().as_secs_f64(),
        at(&trips, 0.5),
        at(&trips, 0.9),
        at(&trips, 1.0),
        at(&nexts, 0.5),
        at(&nexts, 0.9),
        at(&nexts, 1.0)
    );
    Ok(())
}
