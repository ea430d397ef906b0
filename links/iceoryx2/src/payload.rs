//! The wire messages as iceoryx2 payloads. The messages themselves ([`wire::msg`]) know
//! no transport; here each is wrapped in a transparent newtype that iceoryx2 may send
//! zero-copy, under a type name that carries the layout version, so that a process built
//! from another version of the wire contract cannot even open the service.

use bytemuck::Pod;
use iceoryx2::prelude::ZeroCopySend;
use wire::msg::{CommandMsg, NeighbourMsg, StateMsg};

/// A wire message in shared memory.
#[derive(Debug, Clone, Copy)]
#[repr(transparent)]
pub(crate) struct Shm<T>(pub(crate) T);

/// A wire message's name for iceoryx2's type check.
pub(crate) trait Named: Pod {
    /// `formation::<Type>/v<layout>`
    const NAME: &'static str;
}

impl Named for StateMsg {
    const NAME: &'static str = "formation::StateMsg/v2";
}
impl Named for NeighbourMsg {
    const NAME: &'static str = "formation::NeighbourMsg/v2";
}
impl Named for CommandMsg {
    const NAME: &'static str = "formation::CommandMsg/v2";
}

// SAFETY: `Shm<T>` is `repr(transparent)` over a `Pod` type: `repr(C)`, no pointers, no
// padding, every bit pattern valid, the same layout in every process built from this
// workspace (the type name carries the layout version, checked to match wire::msg::LAYOUT).
unsafe impl<T: Named> ZeroCopySend for Shm<T> {
    unsafe fn type_name() -> &'static str {
        T::NAME
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_carry_the_layout_version() {
        let v = format!("/v{}", wire::msg::LAYOUT);
        for name in [StateMsg::NAME, NeighbourMsg::NAME, CommandMsg::NAME] {
            assert!(name.ends_with(&v), "{name} does not end in {v}");
        }
    }
}
