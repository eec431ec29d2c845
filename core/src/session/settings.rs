//! What a pendant sets with `SetHyper`: the learner's hyper-parameters, how many instructions
//! the buffer keeps and how long an episode lasts; and its conversions to and from the wire.
//!
//! The conversions live here, not in `wire`, so that the wire protocol knows nothing of the
//! learner: `wire` carries plain numbers ([`WireHyper`]), the session checks them.

use crate::learn::{Hyper, HyperError};
use crate::plan::Config;
use crate::wire::WireHyper;
use core::fmt;

/// A robot's settings. Invariants (checked by [`Settings::new`]): valid [`Hyper`], buffer limit
/// and episode length at least 1. (A session also refuses a limit above its capacity.)
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    hyper: Hyper,
    buffer_limit: u32,
    max_steps: u16,
}

/// Why settings were refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SettingsError {
    /// The hyper-parameters are out of range.
    Hyper(HyperError),
    /// The buffer limit is 0 (or, for a session, above its capacity).
    BufferLimit,
    /// The episode length is 0.
    MaxSteps,
}

impl fmt::Display for SettingsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SettingsError::Hyper(e) => e.fmt(f),
            SettingsError::BufferLimit => {
                f.write_str("the buffer limit must be between 1 and the buffer's capacity")
            }
            SettingsError::MaxSteps => f.write_str("an episode must allow at least 1 step"),
        }
    }
}

impl core::error::Error for SettingsError {}

impl From<HyperError> for SettingsError {
    fn from(e: HyperError) -> Self {
        SettingsError::Hyper(e)
    }
}

impl Settings {
    /// Checks and builds settings.
    pub fn new(hyper: Hyper, buffer_limit: u32, max_steps: u16) -> Result<Self, SettingsError> {
        if buffer_limit == 0 {
            return Err(SettingsError::BufferLimit);
        }
        if max_steps == 0 {
            return Err(SettingsError::MaxSteps);
        }
        Ok(Settings {
            hyper,
            buffer_limit,
            max_steps,
        })
    }

    /// Settings the caller knows to be valid (a session's own, or `B >= 1` and the default
    /// episode length).
    pub(super) const fn unchecked(hyper: Hyper, buffer_limit: u32, max_steps: u16) -> Self {
        Settings {
            hyper,
            buffer_limit,
            max_steps,
        }
    }

    /// The learner's hyper-parameters.
    pub const fn hyper(&self) -> &Hyper {
        &self.hyper
    }

    /// How many instructions the buffer keeps.
    pub const fn buffer_limit(&self) -> u32 {
        self.buffer_limit
    }

    /// Steps after which an episode ends without reaching the goal.
    pub const fn max_steps(&self) -> u16 {
        self.max_steps
    }
}

impl From<Settings> for WireHyper {
    fn from(s: Settings) -> Self {
        let plan = s.hyper.plan();
        WireHyper {
            gamma: plan.gamma(),
            beta: plan.beta(),
            horizon: plan.horizon(),
            alpha: s.hyper.alpha(),
            gradient_steps: s.hyper.gradient_steps(),
            batch: s.hyper.batch(),
            buffer_limit: s.buffer_limit,
            max_steps: s.max_steps,
            // The number of teachers is the learner's, not a setting: the session fills it in.
            teachers: 1,
        }
    }
}

impl TryFrom<WireHyper> for Settings {
    type Error = SettingsError;

    fn try_from(w: WireHyper) -> Result<Self, SettingsError> {
        let plan = Config::new(w.gamma, w.beta, w.horizon).map_err(HyperError::Plan)?;
        let hyper = Hyper::new(plan, w.alpha, w.gradient_steps, w.batch)?;
        Settings::new(hyper, w.buffer_limit, w.max_steps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_round_trip_through_the_wire_and_are_checked() {
        let s = Settings::new(Hyper::PAPER, 10_000, 100).unwrap();
        let w = WireHyper::from(s);
        assert_eq!((w.gamma, w.beta, w.horizon), (0.9, 10.0, 50));
        assert_eq!((w.alpha, w.gradient_steps, w.batch), (0.001, 100, 100));
        assert_eq!((w.buffer_limit, w.max_steps), (10_000, 100));
        assert_eq!(Settings::try_from(w), Ok(s));
        for (bad, want) in [
            (
                WireHyper { gamma: 1.5, ..w },
                SettingsError::Hyper(HyperError::Plan(crate::plan::ConfigError::Gamma)),
            ),
            (
                WireHyper { batch: 0, ..w },
                SettingsError::Hyper(HyperError::Batch),
            ),
            (
                WireHyper {
                    buffer_limit: 0,
                    ..w
                },
                SettingsError::BufferLimit,
            ),
            (WireHyper { max_steps: 0, ..w }, SettingsError::MaxSteps),
        ] {
            assert_eq!(Settings::try_from(bad), Err(want));
        }
    }
}
