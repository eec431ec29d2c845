//! How long the pendant waits for an answer before it sends a request again: TCP's
//! retransmission timer (RFC 6298) for a link whose round trip the pendant measures.
//!
//! `SRTT` and `RTTVAR` follow each measured round trip (`RTTVAR <- 3/4 RTTVAR + 1/4 |SRTT - R|`,
//! `SRTT <- 7/8 SRTT + 1/8 R`, the first sample sets `SRTT = R`, `RTTVAR = R/2`), and the timeout
//! is `RTO = SRTT + 4 RTTVAR`, kept within `[min, max]`. Before the first sample the RTO is
//! [`RetransmitTimer::INITIAL`], one second as RFC 6298 starts (or `max` if that is shorter):
//! a robot on a fast link answers in microseconds to milliseconds, so a handshake or the first
//! instruction update whose frame was lost costs a second, not the longest wait; a robot that
//! is still booting gets the handshake every second seven times, then after 2, 4, ... seconds.
//!
//! Karn's rule: a request that had to be sent again gives no sample (its answer may belong to
//! either sending). Each timeout after the first [`RetransmitTimer::LINEAR`] doubles the RTO
//! for the next sending: a request and its first six retransmissions wait one RTO each, as
//! Linux's linear timeouts for thin streams do (one request outstanding at a time, so a lost
//! frame is found only by its timeout; Linux keeps six too), then the waits double. At 20 %
//! loss per frame about half the sendings of a feedback exchange lose a frame (the request or
//! one of its two answers), so the chance of `n` losses in a row halves as the doubled wait
//! doubles: doubling after two timeouts made the rare long streaks cost the longest wait (an
//! exchange that lost 11 sendings waited 22 s) and the waits of an episode were dominated by
//! them. What happens to
//! the back-off when the answer comes:
//!
//! - an answer to a request sent once is a sample, and the back-off is gone;
//! - an answer to a request sent more than once also ends the back-off ([`RetransmitTimer::
//!   answered`]): the robot is there and answering, and a frame lost at random says nothing
//!   about the next one. (The old rule kept the back-off until an exchange went through on its
//!   first try; at 20 % loss per frame, when only half the feedback exchanges do, every wait
//!   piled up to the longest and a 100-step episode took minutes.)
//! - except after [`RetransmitTimer::KEEP_AFTER`] answered exchanges in a row that all needed
//!   a retransmission: then the RTO is likely shorter than the robot's round trip (the robot
//!   got slower: with an answer that only ever comes after a retransmission, Karn's rule never
//!   gives a sample), and the back-off is kept, as RFC 6298 keeps it, until an answer to a
//!   single sending measures the round trip again. Until then the robot only receives
//!   harmless repeats (it answers a repeated request with the same answers).
//!
//! Unlike the RFC's one-second floor, meant for the Internet, the floor here is 50 ms: a robot
//! on a serial line or loopback answers in microseconds to milliseconds, and the floor only has
//! to cover a busy host's scheduling delays. A lossy loopback link then costs tens of
//! milliseconds per lost frame (docs/reliability.md has the measurements). (A retransmission
//! that was not needed is harmless: the robot answers a repeated feedback with the same answers,
//! by its sequence numbers.)

use std::time::Duration;

/// One round-trip estimator and its timeout.
#[derive(Clone, Copy, Debug)]
pub struct RetransmitTimer {
    srtt: Option<Duration>,
    rttvar: Duration,
    rto: Duration,
    min: Duration,
    max: Duration,
    /// Timeouts since the back-off was last undone: the RTO is doubled this many times.
    backoff: u32,
    /// Answered exchanges in a row that needed a retransmission.
    resent_in_a_row: u32,
}

impl RetransmitTimer {
    /// The smallest RTO: above the scheduling delays of a busy host, so that a robot that
    /// answers in microseconds is not sent every request twice.
    pub const MIN: Duration = Duration::from_millis(50);

    /// The RTO before the first sample (RFC 6298, 2.1), unless the longest wait is shorter.
    pub const INITIAL: Duration = Duration::from_secs(1);

    /// Timeouts of a request that do not double the wait.
    pub const LINEAR: u32 = 6;

    /// After this many answered exchanges in a row that each needed a retransmission, an
    /// answer no longer undoes the back-off: the RTO is likely too short for the robot.
    pub const KEEP_AFTER: u32 = 8;

    /// A timer whose RTO never exceeds `max`; it is [`RetransmitTimer::INITIAL`] (at most
    /// `max`) until the first sample.
    pub fn new(max: Duration) -> Self {
        let max = max.max(Self::MIN);
        RetransmitTimer {
            srtt: None,
            rttvar: Duration::ZERO,
            rto: Self::INITIAL.clamp(Self::MIN, max),
            min: Self::MIN,
            max,
            backoff: 0,
            resent_in_a_row: 0,
        }
    }

    /// How long to wait for the answer to the request about to be sent.
    pub fn timeout(&self) -> Duration {
        let doublings = self.backoff.saturating_sub(Self::LINEAR);
        let factor = 1u32 << doublings.min(16);
        self.rto.saturating_mul(factor).min(self.max)
    }

    /// The round trip of a request that was sent once (Karn's rule: only those). Undoes the
    /// back-off.
    pub fn sample(&mut self, rtt: Duration) {
        let (srtt, rttvar) = match self.srtt {
            None => (rtt, rtt / 2),
            Some(srtt) => {
                let delta = srtt.abs_diff(rtt);
                (srtt * 7 / 8 + rtt / 8, self.rttvar * 3 / 4 + delta / 4)
            }
        };
        self.srtt = Some(srtt);
        self.rttvar = rttvar;
        self.rto = (srtt + rttvar * 4).clamp(self.min, self.max);
        self.backoff = 0;
        self.resent_in_a_row = 0;
    }

    /// The answer to a request that was sent more than once came: no sample (Karn's rule), but
    /// the back-off is undone, unless [`RetransmitTimer::KEEP_AFTER`] exchanges in a row have
    /// now needed a retransmission (then it is kept until [`RetransmitTimer::sample`]).
    pub fn answered(&mut self) {
        self.resent_in_a_row = self.resent_in_a_row.saturating_add(1);
        if self.resent_in_a_row < Self::KEEP_AFTER {
            self.backoff = 0;
        }
    }

    /// No answer came within [`RetransmitTimer::timeout`]: wait twice as long next time (after
    /// the first [`RetransmitTimer::LINEAR`] timeouts).
    pub fn back_off(&mut self) {
        self.backoff = self.backoff.saturating_add(1);
    }

    /// The smoothed round trip, once measured.
    pub fn srtt(&self) -> Option<Duration> {
        self.srtt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn follows_rfc_6298() {
        let mut t = RetransmitTimer::new(5000 * MS);
        assert_eq!(t.timeout(), 1000 * MS);
        t.sample(100 * MS);
        // SRTT 100, RTTVAR 50: RTO 300.
        assert_eq!(t.timeout(), 300 * MS);
        t.sample(100 * MS);
        // RTTVAR 3/4 * 50 + 1/4 * 0 = 37.5, SRTT 100: RTO 250.
        assert_eq!(t.timeout(), 250 * MS);
        t.sample(200 * MS);
        // RTTVAR 3/4 * 37.5 + 1/4 * 100 = 53.125; SRTT 7/8 * 100 + 1/8 * 200 = 112.5.
        assert_eq!(t.srtt(), Some(Duration::from_micros(112_500)));
        assert_eq!(t.timeout(), Duration::from_micros(112_500 + 4 * 53_125));
    }

    #[test]
    fn backs_off_within_bounds() {
        let mut t = RetransmitTimer::new(1000 * MS);
        t.sample(Duration::from_micros(50));
        // A fast link: the floor.
        assert_eq!(t.timeout(), RetransmitTimer::MIN);
        // LINEAR timeouts at the same wait, then doubling.
        for _ in 0..RetransmitTimer::LINEAR {
            t.back_off();
        }
        assert_eq!(t.timeout(), RetransmitTimer::MIN);
        t.back_off();
        assert_eq!(t.timeout(), 2 * RetransmitTimer::MIN);
        t.back_off();
        assert_eq!(t.timeout(), 4 * RetransmitTimer::MIN);
        for _ in 0..40 {
            t.back_off();
        }
        assert_eq!(t.timeout(), 1000 * MS);
        // An answer to a request sent once resets the backoff.
        t.sample(Duration::from_micros(50));
        assert_eq!(t.timeout(), RetransmitTimer::MIN);
    }

    /// Before the first round trip is measured the wait is a second (RFC 6298's initial RTO),
    /// not the longest one allowed: a lost handshake on a fast link costs a second, not five.
    #[test]
    fn the_first_wait_is_a_second_not_the_longest() {
        assert_eq!(RetransmitTimer::new(5000 * MS).timeout(), 1000 * MS);
        assert_eq!(RetransmitTimer::new(60_000 * MS).timeout(), 1000 * MS);
        // Never above the longest wait, nor below the floor.
        assert_eq!(RetransmitTimer::new(200 * MS).timeout(), 200 * MS);
        assert_eq!(RetransmitTimer::new(MS).timeout(), RetransmitTimer::MIN);
        // A robot that does not answer yet (still booting) gets the request every second
        // seven times (LINEAR timeouts without doubling), then after 2, 4 and 5 seconds.
        let mut t = RetransmitTimer::new(5000 * MS);
        let waits: Vec<Duration> = (0..10)
            .map(|_| {
                let w = t.timeout();
                t.back_off();
                w
            })
            .collect();
        assert_eq!(
            waits,
            [1000, 1000, 1000, 1000, 1000, 1000, 1000, 2000, 4000, 5000].map(|w| w * MS)
        );
    }

    /// Any answer ends the back-off, also one to a request that had to be sent again; Karn's
    /// rule still holds: that answer is no sample.
    #[test]
    fn any_answer_undoes_the_back_off_without_a_sample() {
        let mut t = RetransmitTimer::new(5000 * MS);
        t.sample(100 * MS);
        assert_eq!(t.timeout(), 300 * MS);
        for _ in 0..RetransmitTimer::LINEAR + 3 {
            t.back_off();
        }
        assert_eq!(t.timeout(), 2400 * MS);
        t.answered();
        assert_eq!(t.timeout(), 300 * MS, "the back-off is undone");
        assert_eq!(t.srtt(), Some(100 * MS), "and the answer was no sample");
        // Before any sample, too: back to the initial second, still unmeasured.
        let mut t = RetransmitTimer::new(5000 * MS);
        for _ in 0..RetransmitTimer::LINEAR + 2 {
            t.back_off();
        }
        assert_eq!(t.timeout(), 4000 * MS);
        t.answered();
        assert_eq!(t.timeout(), 1000 * MS);
        assert_eq!(t.srtt(), None);
    }

    /// Total wait of `exchanges` exchanges that each lose their first `lost` sendings and get
    /// the answer to the next: a link that loses frames now and then.
    fn lossy_waits(t: &mut RetransmitTimer, exchanges: u32, lost: u32) -> Duration {
        let mut waited = Duration::ZERO;
        for _ in 0..exchanges {
            for _ in 0..lost {
                waited += t.timeout();
                t.back_off();
            }
            t.answered();
        }
        waited
    }

    /// Losses that keep coming do not pile the waits up to the longest: each lost frame costs
    /// one RTO (the old timer doubled it at every loss until an exchange went through on its
    /// first try: 0.3 + 0.6 + 1.2 + 2.4 + 4.8 + 5 + 5 s), also when an exchange loses three
    /// sendings in a row (the old timer: 0.3 + 0.6 + 1.2 s for the first), or six.
    #[test]
    fn losses_in_a_row_cost_one_rto_each() {
        let n = RetransmitTimer::KEEP_AFTER - 1;
        let mut t = RetransmitTimer::new(5000 * MS);
        t.sample(100 * MS);
        assert_eq!(lossy_waits(&mut t, n, 1), n * 300 * MS);
        assert_eq!(t.timeout(), 300 * MS);
        let mut t = RetransmitTimer::new(5000 * MS);
        t.sample(100 * MS);
        assert_eq!(lossy_waits(&mut t, n, 3), 3 * n * 300 * MS);
        assert_eq!(t.timeout(), 300 * MS);
        let lost = RetransmitTimer::LINEAR;
        let mut t = RetransmitTimer::new(5000 * MS);
        t.sample(100 * MS);
        assert_eq!(lossy_waits(&mut t, n, lost), lost * n * 300 * MS);
        // The seventh loss in a row of one exchange is the first to double the wait.
        let mut t = RetransmitTimer::new(5000 * MS);
        t.sample(100 * MS);
        for _ in 0..=lost {
            t.back_off();
        }
        assert_eq!(t.timeout(), 600 * MS);
    }

    /// A robot whose round trip grew past the RTO answers only after a retransmission, which
    /// Karn's rule never measures: after `KEEP_AFTER` such exchanges the back-off is kept, the
    /// wait grows past the round trip, and an answer to a single sending measures it.
    #[test]
    fn a_robot_slower_than_the_rto_is_measured_in_the_end() {
        let rtt = 1000 * MS;
        let mut t = RetransmitTimer::new(5000 * MS);
        t.sample(100 * MS);
        // One exchange with a robot that answers every request after `rtt`, losing nothing;
        // returns how many times the request was sent.
        let exchange = |t: &mut RetransmitTimer| {
            let (mut elapsed, mut sendings) = (Duration::ZERO, 1);
            loop {
                let wait = t.timeout();
                if elapsed + wait >= rtt {
                    if sendings == 1 {
                        t.sample(rtt);
                    } else {
                        t.answered();
                    }
                    return sendings;
                }
                elapsed += wait;
                t.back_off();
                sendings += 1;
            }
        };
        let sendings: Vec<u32> = (0..RetransmitTimer::KEEP_AFTER + 5)
            .map(|_| exchange(&mut t))
            .collect();
        let keep = RetransmitTimer::KEEP_AFTER as usize;
        // Waits of 300 ms: answered at the fourth sending.
        assert!(sendings[..keep].iter().all(|&s| s == 4), "{sendings:?}");
        // The back-off kept after KEEP_AFTER exchanges (3 timeouts): the next exchange waits
        // 300 ms four times again (6 timeouts kept), the one after 300, 600 and 1200 ms; then
        // sent once, measured, and from then on the RTO covers the round trip.
        assert_eq!(&sendings[keep..], [4, 3, 1, 1, 1], "{sendings:?}");
        let mut srtt = 100 * MS;
        for _ in 0..3 {
            srtt = srtt * 7 / 8 + rtt / 8;
        }
        assert_eq!(t.srtt(), Some(srtt));
        assert!(t.timeout() > rtt);
    }
}
