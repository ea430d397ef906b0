//! What receivers refuse, and why: every process counts the messages it drops, per
//! reason, so that a forged or broken sender shows up in the run record instead of
//! silently steering a vehicle.

use serde::{Deserialize, Serialize};

use crate::msg::LAYOUT;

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
