//! `host-sim study`: serve a user study (`--config FILE --out DIR`), or take part in one
//! with simulated participants (`study simulate`).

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
        bail!("study needs --config FILE and --out DIR (or: study simulate)");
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
    let mut all = Vec::new();
    for h in handles {
        let out = h
            .join()
            .map_err(|_| anyhow::anyhow!("a simulated participant panicked"))?
            .context("a simulated participant")?;
        let mut rt: Vec<f64> = out
            .round_trips
            .iter()
            .map(|d| d.as_secs_f64() * 1e3)
            .collect();
        rt.sort_by(f64::total_cmp);
        let med = rt.get(rt.len() / 2).copied().unwrap_or(f64::NAN);
        println!(
            "{}: {} answers, {} questionnaires, median round trip {med:.2} ms",
            out.code, out.answers, out.questionnaires
        );
        all.extend(rt);
    }
    all.sort_by(f64::total_cmp);
    let at = |q: f64| {
        all.get(((all.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    println!(
        "{participants} participants, {} answers in {:.1} s: round trip median {:.2} ms, 90th percentile {:.2} ms, max {:.2} ms",
        all.len(),
        started.elapsed().as_secs_f64(),
        at(0.5),
        at(0.9),
        at(1.0)
    );
    Ok(())
}
