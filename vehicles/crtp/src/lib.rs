//! CRTP, the Crazy RealTime Protocol of Bitcraze's Crazyflies, as pure code: the packets
//! that the swarm's ground side (`vehicle-plant`) and its simulated Crazyflies
//! (`vehicle-sim`) exchange, each encoded and decoded by one function pair, so that both
//! sides speak exactly the bytes of Bitcraze's own code. The byte layouts are those of
//! `cflib` 0.1.34 (the ground) and the Crazyflie firmware (the vehicle), and the suite
//! checks them against `cflib`'s own encoding (`tests/tests/crtp_bytes.rs`).
//!
//! A packet is a header byte (`port << 4 | 0b1100 | channel`, the two middle bits set as
//! cflib sets them for the bootloader's sake) and at most [`MAX_DATA`] bytes; on UDP it is
//! one datagram, on a Crazyradio one radio payload.
//!
//! - [`packet`]: the header, the ports and the link's own packets;
//! - [`commander`]: the generic commander's setpoints (full state, position, stop, the
//!   setpoint-stop notice) and the legacy RPYT setpoint;
//! - [`high_level`]: the high-level commander (take-off, land, go-to, stop);
//! - [`supervisor`]: arming and the emergency stop (and their pre-protocol-12 forms);
//! - [`toc`]: the tables of contents of the log and parameter subsystems (v2);
//! - [`log`]: log blocks and their data;
//! - [`param`]: parameter reads and writes;
//! - [`platform`]: the platform's version answers and the memory subsystem's count.

#![warn(missing_docs)]

pub mod commander;
pub mod high_level;
pub mod log;
pub mod packet;
pub mod param;
pub mod platform;
pub mod supervisor;
pub mod toc;

pub use packet::{Packet, Port, MAX_DATA};

/// Why bytes are no packet of the kind asked for, or values fit no packet.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CrtpError {
    /// an empty datagram
    #[error("an empty datagram: a CRTP packet has at least its header byte")]
    Empty,
    /// more than [`MAX_DATA`] bytes after the header
    #[error("{0} data bytes: a CRTP packet carries at most 30")]
    TooLong(usize),
    /// the packet is on another port or channel, or of another type
    #[error("not a {0} packet")]
    Kind(&'static str),
    /// fewer bytes than its kind has
    #[error("a {kind} packet of {len} data bytes, {need} expected")]
    Short {
        /// what it should have been
        kind: &'static str,
        /// its length
        len: usize,
        /// the length of its kind
        need: usize,
    },
    /// a value that does not fit its field (cflib raises `struct.error` there)
    #[error("{what} = {value} does not fit the packet's {field}")]
    Range {
        /// which value
        what: &'static str,
        /// the value
        value: f64,
        /// its field, e.g. "int16 mm"
        field: &'static str,
    },
    /// a name that is not NUL-terminated text
    #[error("a TOC entry without its NUL-terminated group and name")]
    Name,
}

/// Little-endian readers over a packet's data, each naming the packet kind on a short read.
pub(crate) struct Reader<'a> {
    data: &'a [u8],
    at: usize,
    kind: &'static str,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(data: &'a [u8], kind: &'static str) -> Self {
        Self { data, at: 0, kind }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], CrtpError> {
        let end = self.at + N;
        let b = self.data.get(self.at..end).ok_or(CrtpError::Short {
            kind: self.kind,
            len: self.data.len(),
            need: end,
        })?;
        self.at = end;
        let mut out = [0u8; N];
        out.copy_from_slice(b);
        Ok(out)
    }

    pub(crate) fn u8(&mut self) -> Result<u8, CrtpError> {
        Ok(self.take::<1>()?[0])
    }
    pub(crate) fn u16(&mut self) -> Result<u16, CrtpError> {
        Ok(u16::from_le_bytes(self.take()?))
    }
    pub(crate) fn i16(&mut self) -> Result<i16, CrtpError> {
        Ok(i16::from_le_bytes(self.take()?))
    }
    pub(crate) fn u32(&mut self) -> Result<u32, CrtpError> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    pub(crate) fn f32(&mut self) -> Result<f32, CrtpError> {
        Ok(f32::from_le_bytes(self.take()?))
    }
    /// The bytes not read yet.
    pub(crate) fn rest(&self) -> &'a [u8] {
        &self.data[self.at.min(self.data.len())..]
    }
}
