//! The library's errors in the user's words: the `Explain` trait, which names the flag and the
//! value where a flag's value is wrong.

use crate::experiment::ExperimentError;
use crate::experiment::shard::ShardError;
use crate::experiment::sweep::SweepError;
use crate::pendant::{Difference, PendantError, Unsupported};
use crate::run::RunError;
use crate::teacher::TeachError;
use crate::teacher::human::{HeaderDifference, HumanError};
use anyhow::anyhow;
use tutelage_core::LearnError;

/// A library error in the user's words: where a flag's value is wrong, the flag and the value;
/// otherwise the library's own sentence and its causes.
pub(super) trait Explain: std::error::Error + Send + Sync + Sized + 'static {
    /// The error as the user should read it.
    fn explain(self) -> anyhow::Error {
        anyhow::Error::new(self)
    }
}

impl Explain for LearnError {}

impl<E: Explain> Explain for RunError<E> {
    fn explain(self) -> anyhow::Error {
        match self {
            RunError::BufferLimit { limit, max } => {
                anyhow!("--buffer must be in 1..={max}, got {limit}")
            }
            RunError::NoEpisodes => anyhow!("--episodes must be at least 1"),
            RunError::NoSteps => anyhow!("--max-steps must be at least 1"),
            RunError::TraceTooShort { lambda } => anyhow!(
                "--trace-lambda {lambda} does nothing with --trace-len 1 (the default: the scored \
                 step alone): give the steps the trace reaches, --trace-len 2..={} (e.g. 8, as \
                 the traces panel)",
                tutelage_core::MAX_TRACE
            ),
            RunError::Prepopulate { cell, source } => source
                .explain()
                .context(format!("prepopulating cell {cell}")),
            RunError::Begin {
                episode,
                start,
                source,
            } => source
                .explain()
                .context(format!("episode {episode}: cannot start at cell {start}")),
            RunError::Agent {
                episode,
                step,
                source,
            } => source
                .explain()
                .context(format!("episode {episode}, step {step}")),
            RunError::Teacher {
                episode,
                step,
                source,
            } => source
                .explain()
                .context(format!("episode {episode}, step {step}")),
            other => anyhow::Error::new(other),
        }
    }
}

impl Explain for TeachError {
    fn explain(self) -> anyhow::Error {
        match self {
            TeachError::Noise { noise } => {
                anyhow!("--teacher-noise must be a probability in [0, 1], got {noise}")
            }
            TeachError::Human(e) => e.explain(),
            other => anyhow::Error::new(other),
        }
    }
}

/// The flag that sets a key of a human log's header (`RunOptions::header`).
fn header_flag(key: &str) -> Option<&'static str> {
    Some(match key {
        "world" => "--world",
        "seed" => "--seed",
        "gamma" => "--gamma",
        "beta" => "--beta",
        "horizon" => "--horizon",
        "alpha" => "--alpha",
        "steps" => "--gradient-steps",
        "batch" => "--batch",
        "episodes" => "--episodes",
        "max_steps" => "--max-steps",
        "request_feedback" => "--request-feedback",
        "prepopulate" => "--prepopulate",
        "buffer" => "--buffer",
        "follow_instructions" => "--follow-instructions",
        "trace_lambda" => "--trace-lambda",
        "trace_len" => "--trace-len",
        _ => return None,
    })
}

impl Explain for HumanError {
    fn explain(self) -> anyhow::Error {
        match self {
            HumanError::OtherRun { path, differences } => {
                let said: Vec<String> = differences
                    .into_iter()
                    .map(|d| {
                        let flag = header_flag(&d.key).map(str::to_string);
                        HeaderDifference {
                            key: flag.unwrap_or(d.key),
                            ..d
                        }
                        .to_string()
                    })
                    .collect();
                anyhow!(
                    "{}: the log was recorded for another run: {} (replay with the log's options)",
                    path.display(),
                    said.join("; ")
                )
            }
            other => anyhow::Error::new(other),
        }
    }
}

impl Explain for PendantError {
    fn explain(self) -> anyhow::Error {
        match self {
            PendantError::RobotBufferTooSmall { capacity, .. } => anyhow!(
                "the robot's buffer holds at most {capacity} instructions: use --buffer {capacity} or less"
            ),
            PendantError::MaxSteps { max_steps } => anyhow!(
                "--max-steps {max_steps} is too long for the wire (at most {})",
                u16::MAX
            ),
            PendantError::PrepopulateUnavailable => anyhow!(
                "--prepopulate is not available over a link (the protocol instructs only in episodes)"
            ),
            PendantError::Unsupported(Unsupported::FollowInstructions) => anyhow!(
                "--follow-instructions is for train and experiment: a robot takes its own announced \
                 action (its protocol has no setting to follow instructions)"
            ),
            PendantError::Unsupported(Unsupported::Trace) => anyhow!(
                "--trace-lambda and --trace-len are for train and experiment: the robot's protocol \
                 cannot set a trace yet"
            ),
            PendantError::Options(e) => e.explain(),
            PendantError::Unreachable(e) => anyhow::Error::new(e),
            PendantError::RobotNeedsKey => anyhow!(
                "the robot authenticates its frames: give this pendant its pairing key \
                 (--key-file)"
            ),
            PendantError::RobotHasNoKey => anyhow!(
                "the robot does not authenticate its frames: leave out --key-file, or start \
                 the robot with the key"
            ),
            PendantError::WrongKey => anyhow!(
                "the robot refused this pendant's frames as unauthenticated: does it have the \
                 pairing key of --key-file?"
            ),
            PendantError::OtherRun {
                episodes,
                buffered,
                differences,
            } => anyhow!(
                "the robot holds {episodes} episodes and {buffered} instructions taught with \
                 other options than this run's: {}; nothing was taught. Give the robot's options \
                 to continue it, or --reset to start it over (erasing what it learnt)",
                differences
                    .iter()
                    .map(in_flags)
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
            PendantError::Busy => anyhow!(
                "the robot is teaching another pendant (it serves one at a time): try again when \
                 that run is over"
            ),
            other => anyhow::Error::new(other),
        }
    }
}

impl Explain for SweepError {
    fn explain(self) -> anyhow::Error {
        match self {
            SweepError::NoSeeds => anyhow!("--seeds must be at least 1"),
            SweepError::NoEpisodes => anyhow!("--episodes must be at least 1"),
            other => anyhow::Error::new(other),
        }
    }
}

impl Explain for ExperimentError {
    fn explain(self) -> anyhow::Error {
        match self {
            ExperimentError::Sweep(e) => e.explain(),
            e @ ExperimentError::Shard(ShardError::OtherResults { .. }) => {
                anyhow!("{e}: use --replace to replace them, or another --out")
            }
            other => anyhow::Error::new(other),
        }
    }
}

/// What a continued robot was taught with, in the words of the flag that sets it.
fn in_flags(d: &Difference) -> String {
    match d {
        Difference::World { robot, run } => match (robot.builtin, run.builtin) {
            (Some(a), Some(b)) => format!("--world builtin:{a} (this run: builtin:{b})"),
            _ => format!("--world: {robot} (this run: {run})"),
        },
        Difference::Setting { name, robot, run } => {
            format!("--{} {robot} (this run: {run})", name.replace('_', "-"))
        }
        Difference::Teachers { robot, run } => {
            format!("a --teacher of {robot} teachers told apart (this run's has {run})")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::BUFFER_CAPACITY;

    /// The mappings that no host robot can trigger (a host robot holds as many instructions
    /// as the host): a firmware's smaller buffer.
    #[test]
    fn a_robot_buffer_too_small_names_the_flag_and_the_limit() {
        let e = PendantError::RobotBufferTooSmall {
            capacity: 1024,
            buffer: 5000,
        };
        assert_eq!(
            e.explain().to_string(),
            "the robot's buffer holds at most 1024 instructions: use --buffer 1024 or less"
        );
        // Wrapped in a run, an agent's error keeps its words and gains where it happened.
        let e: RunError<PendantError> = RunError::Agent {
            episode: 3,
            step: 7,
            source: PendantError::MaxSteps { max_steps: 70_000 },
        };
        assert_eq!(
            format!("{:#}", e.explain()),
            "episode 3, step 7: --max-steps 70000 is too long for the wire (at most 65535)"
        );
        let e = PendantError::Options(RunError::BufferLimit {
            limit: 0,
            max: BUFFER_CAPACITY,
        });
        assert_eq!(
            e.explain().to_string(),
            "--buffer must be in 1..=16384, got 0"
        );
    }
}
