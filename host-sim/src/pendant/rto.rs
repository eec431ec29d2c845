//! How long the pendant waits for an answer before it sends a request again: TCP's
//! retransmission timer (RFC 6298) for a link whose round trip the pendant measures.
//!
//! `SRTT` and `RTTVAR` follow each measured round trip (`RTTVAR <- 3/4 RTTVAR + 1/4 |SRTT - R|`,
//! `SRTT <- 7/8 SRTT + 1/8 R`, the first sample sets `SRTT = R`, `RTTVAR = R/2`), and the timeout
//! is `RTO = SRTT + 4 RTTVAR`, kept within `[min, max]`. Karn's rule: a request that had to be
//! sent again gives no sample (its answer may belong to either sending). Each timeout doubles
//! the RTO until an answer to a request sent once comes back. Before the first sample the RTO
//! is the longest wait allowed (RFC 6298 starts at one second): the first request is often the
//! handshake with a robot that is still booting, and a robot is better not flooded with
//! requests it cannot answer yet.
//!
//! Unlike the RFC's one-second floor, meant for the Internet, the floor here is 50 ms: a robot
//! on a serial line or loopback answers in microseconds to milliseconds, and the floor only has
//! to cover a busy host's scheduling delays. A lossy loopback link then costs tens of
//! milliseconds per lost frame, not the old fixed five seconds. (A retransmission that was not
//! needed is harmless: the robot answers a repeated feedback with the same answers, by its
//! sequence numbers.)

use std::time::Duration;

/// One round-trip estimator and its timeout.
#[derive(Clone, Copy, Debug)]
pub struct RetransmitTimer {
    srtt: Option<Duration>,
    rttvar: Duration,
    rto: Duration,
    min: Duration,
    max: Duration,
    /// Timeouts since the last sample: the RTO is doubled this many times.
    backoff: u32,
}

impl RetransmitTimer {
    /// The smallest RTO: above the scheduling delays of a busy host, so that a robot that
    /// answers in microseconds is not sent every request twice.
    pub const MIN: Duration = Duration::from_millis(50);

    /// A timer whose RTO never exceeds `max`, and is `max` until the first sample.
    pub fn new(max: Duration) -> Self {
        let max = max.max(Self::MIN);
        RetransmitTimer {
            srtt: None,
            rttvar: Duration::ZERO,
            rto: max,
            min: Self::MIN,
            max,
            backoff: 0,
        }
    }

    /// How long to wait for the answer to the request about to be sent.
    pub fn timeout(&self) -> Duration {
        let factor = 1u32 << self.backoff.min(16);
        self.rto.saturating_mul(factor).min(self.max)
    }

    /// The round trip of a request that was sent once (Karn's rule: only those).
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
    }

    /// No answer came within [`RetransmitTimer::timeout`]: wait twice as long next time.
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
        assert_eq!(t.timeout(), 5000 * MS);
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
        t.back_off();
        t.back_off();
        assert_eq!(t.timeout(), 4 * RetransmitTimer::MIN);
        for _ in 0..40 {
            t.back_off();
        }
        assert_eq!(t.timeout(), 1000 * MS);
        // An answer to a request sent once resets the backoff.
        t.sample(Duration::from_micros(50));
        assert_eq!(t.timeout(), RetransmitTimer::MIN);
        // The first wait is the longest allowed.
        assert_eq!(RetransmitTimer::new(200 * MS).timeout(), 200 * MS);
    }
}
