//! What receivers refuse, and why: every process counts the messages it drops, per
//! reason, so that a forged or broken sender shows up in the run record instead of
//! silently steering a vehicle.

use serde::{Deserialize, Serialize};

use crate::msg::{CommandMsg, FLAG_REPORT, LAYOUT};

/// Why a message was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// its sender id is not the one of the channel it came on
    WrongSender,
    /// its tick is older than the one being computed (or already used)
    StaleTick,
    /// its tick is further ahead than any legitimate sender can be
    FutureTick,
    /// it carries a NaN or an infinite number
    NonFinite,
    /// it was laid out by another version of the wire contract
    WrongLayout,
    /// it cannot be read at all, or its flags make no sense
    Malformed,
}

/// Counts of refused messages, one per [`Reason`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejected {
    /// [`Reason::WrongSender`]
    pub wrong_sender: u64,
    /// [`Reason::StaleTick`]
    pub stale_tick: u64,
    /// [`Reason::FutureTick`]
    pub future_tick: u64,
    /// [`Reason::NonFinite`]
    pub non_finite: u64,
    /// [`Reason::WrongLayout`]
    pub wrong_layout: u64,
    /// [`Reason::Malformed`]
    pub malformed: u64,
}

impl Rejected {
    /// Counts one refusal.
    pub fn add(&mut self, why: Reason) {
        let c = match why {
            Reason::WrongSender => &mut self.wrong_sender,
            Reason::StaleTick => &mut self.stale_tick,
            Reason::FutureTick => &mut self.future_tick,
            Reason::NonFinite => &mut self.non_finite,
            Reason::WrongLayout => &mut self.wrong_layout,
            Reason::Malformed => &mut self.malformed,
        };
        *c += 1;
    }

    /// The counts as a report signal of member `sender` at tick `tick`: a command
    /// message with [`FLAG_REPORT`] whose number fields carry the six counts (exact as
    /// f64 up to 2^53): `u` wrong sender, stale and future tick, `gamma_hat` non-finite,
    /// `alpha` wrong layout, `safety` malformed (saturating at u32::MAX).
    pub fn report(&self, sender: usize, tick: u64) -> CommandMsg {
        let mut m = CommandMsg::signal(sender, tick, FLAG_REPORT);
        m.u[0] = self.wrong_sender as f64;
        m.u[1] = self.stale_tick as f64;
        m.u[2] = self.future_tick as f64;
        m.gamma_hat = self.non_finite as f64;
        m.alpha = self.wrong_layout as f64;
        m.safety = u32::try_from(self.malformed).unwrap_or(u32::MAX);
        m
    }

    /// The counts a report signal carries; None for any other message or one whose
    /// numbers are no counts.
    pub fn from_report(m: &CommandMsg) -> Option<Self> {
        if m.flags & FLAG_REPORT == 0 {
            return None;
        }
        let count = |x: f64| (x.is_finite() && x >= 0.0 && x.fract() == 0.0).then_some(x as u64);
        Some(Self {
            wrong_sender: count(m.u[0])?,
            stale_tick: count(m.u[1])?,
            future_tick: count(m.u[2])?,
            non_finite: count(m.gamma_hat)?,
            wrong_layout: count(m.alpha)?,
            malformed: u64::from(m.safety),
        })
    }

    /// Every refusal.
    pub fn total(&self) -> u64 {
        self.wrong_sender
            + self.stale_tick
            + self.future_tick
            + self.non_finite
            + self.wrong_layout
            + self.malformed
    }

    /// Sums two counts.
    pub fn merged(mut self, o: &Rejected) -> Rejected {
        self.wrong_sender += o.wrong_sender;
        self.stale_tick += o.stale_tick;
        self.future_tick += o.future_tick;
        self.non_finite += o.non_finite;
        self.wrong_layout += o.wrong_layout;
        self.malformed += o.malformed;
        self
    }
}

/// The common checks of every fixed-size message: its layout version, then the sender id
/// the channel stands for. Returns the reason to refuse it, if any.
pub fn check_envelope(layout: u16, sender: u32, expected_sender: u32) -> Option<Reason> {
    if layout != LAYOUT {
        Some(Reason::WrongLayout)
    } else if sender != expected_sender {
        Some(Reason::WrongSender)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_carries_every_count_and_nothing_else_reads_as_one() {
        let r = Rejected {
            wrong_sender: 1,
            stale_tick: 2,
            future_tick: 3,
            non_finite: 1 << 40,
            wrong_layout: 5,
            malformed: 6,
        };
        let m = r.report(3, 77);
        assert_eq!((m.sender, m.tick, m.layout), (3, 77, LAYOUT));
        assert_eq!(Rejected::from_report(&m), Some(r));
        // a command is no report, and a report of no counts is refused
        let c = CommandMsg::new(3, 77, [1.0, 2.0, 3.0], 1.0, None);
        assert_eq!(Rejected::from_report(&c), None);
        let mut bad = m;
        bad.u[1] = f64::NAN;
        assert_eq!(Rejected::from_report(&bad), None);
        bad.u[1] = -1.0;
        assert_eq!(Rejected::from_report(&bad), None);
        bad.u[1] = 0.5;
        assert_eq!(Rejected::from_report(&bad), None);
    }
}
