//! The fault policy of the cyclic exchange: how many consecutive bad cycles are tolerated, and
//! the counters that report what happened. Pure bookkeeping, no I/O, unit-tested on its own.

use super::transport::FrameCounts;
use crate::error::Error;

/// Why one cycle was bad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BadCycle {
    /// The frame did not come back by its deadline (lost, late, corrupted, link loss) or
    /// could not be sent.
    NoAnswer(Error),
    /// The frame came back with the wrong working counter.
    WorkingCounter {
        /// Expected.
        expected: u16,
        /// Received.
        received: u16,
    },
}

impl BadCycle {
    /// The error this bad cycle stands for.
    pub fn error(self) -> Error {
        match self {
            BadCycle::NoAnswer(e) => e,
            BadCycle::WorkingCounter { expected, received } => {
                Error::WorkingCounter { expected, received }
            }
        }
    }
}

/// Counters of the cyclic exchange, reported at the end of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Process-data frames resolved (answered, given up or refused).
    pub cycles: u64,
    /// Frames given up at their deadline (lost, late or corrupted on the way: the transport's
    /// [`FrameCounts`] say which came back later).
    pub lost_frames: u64,
    /// Cycles that came back with a wrong working counter.
    pub wkc_errors: u64,
    /// Longest run of consecutive bad cycles seen.
    pub max_consecutive_bad: u32,
    /// Torque commands clipped by the master's limit.
    pub torque_limited: u64,
    /// Replies that came after the reply to a newer frame (their older data discarded).
    pub reordered: u64,
    /// Frames still unanswered when the stop sequence released the bus, before their
    /// deadline had passed (lost or merely slow: a reply that still comes is counted late).
    pub unanswered_at_stop: u64,
    /// What the transport saw, frame by frame (filled in by the master).
    pub frames: FrameCounts,
}

impl Counters {
    /// All bad cycles.
    pub const fn bad_cycles(&self) -> u64 {
        self.lost_frames + self.wkc_errors
    }
}

/// Tolerates up to `max_consecutive_bad` bad cycles in a row; the next one is fatal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FaultPolicy {
    max_consecutive_bad: u32,
    consecutive: u32,
    counters: Counters,
}

impl FaultPolicy {
    /// A policy that tolerates `max_consecutive_bad` consecutive bad cycles (0: none).
    pub const fn new(max_consecutive_bad: u32) -> Self {
        Self {
            max_consecutive_bad,
            consecutive: 0,
            counters: Counters {
                cycles: 0,
                lost_frames: 0,
                wkc_errors: 0,
                max_consecutive_bad: 0,
                torque_limited: 0,
                reordered: 0,
                unanswered_at_stop: 0,
                frames: FrameCounts {
                    sent: 0,
                    replies: 0,
                    late: 0,
                    duplicates: 0,
                    foreign: 0,
                    malformed: 0,
                    send_errors: 0,
                    receive_errors: 0,
                    rtt_max_us: 0,
                    rtt_hist: [0; 8],
                },
            },
        }
    }

    /// Records a good cycle.
    pub fn good(&mut self) {
        self.counters.cycles += 1;
        self.consecutive = 0;
    }

    /// Records a bad cycle. `Err` when it is one more than the tolerated run: the caller must
    /// stop, and the error says why (the last bad cycle's error).
    pub fn bad(&mut self, what: BadCycle) -> Result<(), Error> {
        self.counters.cycles += 1;
        match what {
            BadCycle::NoAnswer(_) => self.counters.lost_frames += 1,
            BadCycle::WorkingCounter { .. } => self.counters.wkc_errors += 1,
        }
        self.consecutive = self.consecutive.saturating_add(1);
        self.counters.max_consecutive_bad = self.counters.max_consecutive_bad.max(self.consecutive);
        if self.consecutive > self.max_consecutive_bad {
            Err(Error::TooManyBadCycles {
                consecutive: self.consecutive,
                tolerated: self.max_consecutive_bad,
                last: BadCycleKind::of(what),
            })
        } else {
            Ok(())
        }
    }

    /// Records a reply that came after the reply to a newer frame.
    pub fn reordered(&mut self) {
        self.counters.reordered += 1;
    }

    /// Records a frame still unanswered when the bus was released.
    pub fn unanswered_at_stop(&mut self) {
        self.counters.unanswered_at_stop += 1;
    }

    /// Records a torque command clipped by the limit.
    pub fn torque_limited(&mut self) {
        self.counters.torque_limited += 1;
    }

    /// Current run of consecutive bad cycles.
    pub const fn consecutive(&self) -> u32 {
        self.consecutive
    }

    /// The counters so far.
    pub const fn counters(&self) -> Counters {
        self.counters
    }
}

/// The kind of the last bad cycle, kept in [`Error::TooManyBadCycles`] (`Copy` and small).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BadCycleKind {
    /// No answer: the ethercrab error, or `None` when the cycle deadline passed first.
    NoAnswer(Option<ethercrab::error::Error>),
    /// Wrong working counter.
    WorkingCounter {
        /// Expected.
        expected: u16,
        /// Received.
        received: u16,
    },
}

impl BadCycleKind {
    fn of(b: BadCycle) -> Self {
        match b {
            BadCycle::NoAnswer(Error::EtherCat(e)) => BadCycleKind::NoAnswer(Some(e)),
            BadCycle::NoAnswer(_) => BadCycleKind::NoAnswer(None),
            BadCycle::WorkingCounter { expected, received } => {
                BadCycleKind::WorkingCounter { expected, received }
            }
        }
    }
}

impl core::fmt::Display for BadCycleKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            BadCycleKind::NoAnswer(Some(e)) => write!(f, "no answer to the frame ({e})"),
            BadCycleKind::NoAnswer(None) => {
                f.write_str("no answer to the frame (cycle deadline passed)")
            }
            BadCycleKind::WorkingCounter { expected, received } => {
                write!(f, "working counter {received}, expected {expected}")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn tolerates_exactly_n() {
        let mut p = FaultPolicy::new(2);
        let wkc = BadCycle::WorkingCounter {
            expected: 3,
            received: 1,
        };
        p.good();
        assert!(p.bad(wkc).is_ok());
        assert!(p.bad(wkc).is_ok());
        p.good(); // a good cycle resets the run
        assert!(p.bad(wkc).is_ok());
        assert!(p.bad(wkc).is_ok());
        let err = p.bad(wkc).unwrap_err();
        assert_eq!(
            err,
            Error::TooManyBadCycles {
                consecutive: 3,
                tolerated: 2,
                last: BadCycleKind::WorkingCounter {
                    expected: 3,
                    received: 1
                }
            }
        );
        let c = p.counters();
        assert_eq!((c.cycles, c.wkc_errors, c.lost_frames), (7, 5, 0));
        assert_eq!(c.max_consecutive_bad, 3);
    }

    #[test]
    fn zero_tolerance() {
        let mut p = FaultPolicy::new(0);
        assert!(
            p.bad(BadCycle::NoAnswer(Error::NonFinite { what: "x" }))
                .is_err()
        );
        assert_eq!(p.counters().lost_frames, 1);
    }
}
