//! The CRTP header, the ports, and the link layer's own packets (echo, source, null).

use crate::CrtpError;

/// The most data bytes a packet carries after its header (the firmware's
/// `CRTP_MAX_DATA_SIZE`: a radio payload of 32 bytes less the header and a spare byte).
pub const MAX_DATA: usize = 30;

/// The CRTP ports (the firmware's `CRTPPort`, cflib's `CRTPPort`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Port {
    /// text from the vehicle's console
    Console = 0,
    /// parameters
    Param = 2,
    /// the legacy roll/pitch/yaw-rate/thrust setpoint
    Commander = 3,
    /// the memory subsystem
    Mem = 4,
    /// log blocks
    Log = 5,
    /// localization (and, before protocol 12, the emergency stop)
    Localization = 6,
    /// the generic commander: typed setpoints
    CommanderGeneric = 7,
    /// the high-level commander
    SetpointHl = 8,
    /// the supervisor: arming, the emergency stop (protocol 12 and later)
    Supervisor = 9,
    /// the platform: versions, and (before protocol 12) arming
    Platform = 13,
    /// the link layer itself: echo, source, null
    Link = 15,
}

impl Port {
    /// The port of a header's upper four bits, if it is one of ours.
    pub fn from_number(n: u8) -> Option<Self> {
        Some(match n {
            0 => Self::Console,
            2 => Self::Param,
            3 => Self::Commander,
            4 => Self::Mem,
            5 => Self::Log,
            6 => Self::Localization,
            7 => Self::CommanderGeneric,
            8 => Self::SetpointHl,
            9 => Self::Supervisor,
            13 => Self::Platform,
            15 => Self::Link,
            _ => return None,
        })
    }
}

/// One CRTP packet: a port, a channel (0 to 3) and its data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packet {
    /// the port number (0 to 15; see [`Port`])
    pub port: u8,
    /// the channel (0 to 3)
    pub channel: u8,
    /// at most [`MAX_DATA`] bytes
    pub data: Vec<u8>,
}

impl Packet {
    /// A packet on `port`, `channel`.
    pub fn new(port: Port, channel: u8, data: Vec<u8>) -> Self {
        Self {
            port: port as u8,
            channel: channel & 0x03,
            data,
        }
    }

    /// The header byte as cflib builds it (`crtpstack.py` `_update_header`): the port in
    /// the upper nibble, bits 2 and 3 set (the bootloader's legacy), the channel below.
    pub fn header(&self) -> u8 {
        ((self.port & 0x0F) << 4) | (3 << 2) | (self.channel & 0x03)
    }

    /// Whether it is on `port`, `channel`.
    pub fn is(&self, port: Port, channel: u8) -> bool {
        self.port == port as u8 && self.channel == channel
    }

    /// The port, if it is one of ours.
    pub fn known_port(&self) -> Option<Port> {
        Port::from_number(self.port)
    }

    /// The header and the data: one UDP datagram (cflib's UDP driver, CrazySim).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(1 + self.data.len());
        b.push(self.header());
        b.extend_from_slice(&self.data);
        b
    }

    /// A datagram as a packet. The header's bits 2 and 3 are ignored (the firmware's
    /// answers leave them clear, cflib's requests set them).
    pub fn from_bytes(b: &[u8]) -> Result<Self, CrtpError> {
        let (&h, data) = b.split_first().ok_or(CrtpError::Empty)?;
        if data.len() > MAX_DATA {
            return Err(CrtpError::TooLong(data.len()));
        }
        Ok(Self {
            port: h >> 4,
            channel: h & 0x03,
            data: data.to_vec(),
        })
    }

    /// The null packet a Crazyradio link polls with (header `0xFF`, no data): it carries
    /// nothing for any port.
    pub fn is_null(b: &[u8]) -> bool {
        b.first().is_some_and(|h| h & 0xF3 == 0xF3)
    }
}

/// The link layer's channel 0: an echo (cflib measures its latency with them).
pub const LINK_ECHO: u8 = 0;
/// The link layer's channel 1: the link's source, asked once at connection.
pub const LINK_SOURCE: u8 = 1;

/// cflib's latency ping (`link_statistics.py`, `<Bd`): a 0 and a time (s), on the echo
/// channel; the vehicle sends it back unchanged. The ground side sends one every 100 ms
/// to keep the link active and to hear that it lives.
pub fn echo_ping(t: f64) -> Packet {
    let mut d = vec![0u8];
    d.extend_from_slice(&t.to_le_bytes());
    Packet::new(Port::Link, LINK_ECHO, d)
}

/// The firmware's answer to a source request: "Bitcraze Crazyflie", NUL-padded to 30
/// bytes (`crtpservice.c`).
pub fn link_source_answer() -> Packet {
    let mut d = b"Bitcraze Crazyflie".to_vec();
    d.resize(MAX_DATA, 0);
    Packet::new(Port::Link, LINK_SOURCE, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_are_cflibs_and_datagrams_round_trip() {
        let p = Packet::new(Port::CommanderGeneric, 0, vec![0]);
        assert_eq!(p.header(), 0x7C);
        assert_eq!(Packet::new(Port::Param, 3, vec![]).header(), 0x2F);
        assert_eq!(Packet::new(Port::Link, 1, vec![]).header(), 0xFD);
        assert_eq!(Packet::from_bytes(&p.to_bytes()).unwrap(), p);
        // the firmware's answers have bits 2 and 3 clear
        let a = Packet::from_bytes(&[0x51, 6, 1, 0]).unwrap();
        assert!(a.is(Port::Log, 1) && a.data == vec![6, 1, 0]);
        assert_eq!(Packet::from_bytes(&[]), Err(CrtpError::Empty));
        assert_eq!(Packet::from_bytes(&[0x7C; 32]), Err(CrtpError::TooLong(31)));
        assert!(
            Packet::is_null(&[0xFF]) && Packet::is_null(&[0xF3, 1]) && !Packet::is_null(&[0xFD])
        );
        assert_eq!(link_source_answer().data.len(), 30);
    }
}
