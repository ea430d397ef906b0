//! The platform's version answers (port 13, channel 1) and the memory subsystem's count
//! (port 4), which cflib asks for while it connects.

use crate::packet::{Packet, Port};

/// The platform's version channel.
pub const VERSION: u8 = 1;
/// `VERSION_GET_PROTOCOL`
pub const GET_PROTOCOL: u8 = 0;
/// `VERSION_GET_FIRMWARE`
pub const GET_FIRMWARE: u8 = 1;
/// `VERSION_GET_DEVICE_TYPE`
pub const GET_DEVICE_TYPE: u8 = 2;
/// The CRTP protocol version this project's vehicles speak and its ground side expects:
/// the firmware's `CRTP_PROTOCOL_VERSION` since 2024.10 (the supervisor's port, the
/// arming request there).
pub const PROTOCOL_VERSION: u8 = 12;

/// The ground's request for the protocol version.
pub fn protocol_request() -> Packet {
    Packet::new(Port::Platform, VERSION, vec![GET_PROTOCOL])
}

/// The vehicle's answer: `[0, version as int32 LE]`, five bytes as the firmware's
/// `versionCommandProcess` writes them (`*(int*)&data[1] = CRTP_PROTOCOL_VERSION`, size
/// 5); cflib reads only `data[1]`.
pub fn protocol_answer(version: u8) -> Packet {
    let mut d = vec![GET_PROTOCOL];
    d.extend_from_slice(&i32::from(version).to_le_bytes());
    Packet::new(Port::Platform, VERSION, d)
}

/// The command of a request on the version channel (`GET_PROTOCOL`, `GET_FIRMWARE`,
/// `GET_DEVICE_TYPE`), as the vehicle reads it.
pub fn decode_version_request(p: &Packet) -> Option<u8> {
    p.is(Port::Platform, VERSION)
        .then(|| p.data.first().copied())
        .flatten()
}

/// The platform's command channel, where the pre-protocol-12 arming request arrives.
pub const COMMAND: u8 = 0;
/// `PLATFORM_REQUEST_ARMING` on [`COMMAND`].
pub const REQUEST_ARMING: u8 = 1;

/// The firmware's answer to the pre-12 arming request on the platform port
/// (`platformservice.c`, deprecated but still handled): `[1, success, armed]`.
pub fn legacy_arm_answer(success: bool, armed: bool) -> Packet {
    Packet::new(
        Port::Platform,
        COMMAND,
        vec![REQUEST_ARMING, u8::from(success), u8::from(armed)],
    )
}

/// The protocol version of an answer.
pub fn decode_protocol_answer(p: &Packet) -> Option<u8> {
    (p.is(Port::Platform, VERSION) && p.data.first() == Some(&GET_PROTOCOL))
        .then(|| p.data.get(1).copied())
        .flatten()
}

/// The vehicle's answer to a text query (`GET_FIRMWARE`, `GET_DEVICE_TYPE`): the command
/// and the text.
pub fn text_answer(cmd: u8, text: &str) -> Packet {
    let mut d = vec![cmd];
    d.extend_from_slice(text.as_bytes());
    d.truncate(crate::MAX_DATA);
    Packet::new(Port::Platform, VERSION, d)
}

/// The memory subsystem's info channel and its `CMD_INFO_NBR` (how many memories).
pub const MEM_INFO: u8 = 0;
/// `CMD_INFO_NBR`
pub const MEM_INFO_NBR: u8 = 1;

/// The vehicle's answer to the memory count: none here (no decks, no EEPROM to read).
pub fn mem_count_answer(count: u8) -> Packet {
    Packet::new(Port::Mem, MEM_INFO, vec![MEM_INFO_NBR, count])
}

/// Whether `p` is the ground's request for the memory count (`[1]` on the info channel).
pub fn is_mem_count_request(p: &Packet) -> bool {
    p.is(Port::Mem, MEM_INFO) && p.data.first() == Some(&MEM_INFO_NBR)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn answers_are_the_firmwares_bytes() {
        // cflib 0.1.34 against the firmware: `DD 00` answered `D1 00 0c 00 00 00`
        let a = protocol_answer(PROTOCOL_VERSION);
        assert_eq!(a.data, vec![0, 12, 0, 0, 0]);
        assert_eq!(decode_protocol_answer(&a), Some(12));
        assert_eq!(
            decode_version_request(&protocol_request()),
            Some(GET_PROTOCOL)
        );
        assert_eq!(mem_count_answer(0).to_bytes(), vec![0x4C, 1, 0]);
        assert!(is_mem_count_request(
            &Packet::from_bytes(&[0x4C, 1]).unwrap()
        ));
        assert_eq!(legacy_arm_answer(true, true).data, vec![1, 1, 1]);
        assert_eq!(
            text_answer(GET_DEVICE_TYPE, "CF21").data,
            b"\x02CF21".to_vec()
        );
    }
}
