//! Parameters (port 2): reads and writes by TOC id, and the misc channel's set-by-name
//! and extended-type query. The formats are the firmware's `param_logic.c` (v2), as
//! cflib's `Param` sends and reads them.

use crate::packet::{Packet, Port};
use crate::{CrtpError, Reader};

/// The read channel: `[id u16]`, answered `[id u16, status, value]`.
pub const READ: u8 = 1;
/// The write channel: `[id u16, value]`, answered with the same bytes.
pub const WRITE: u8 = 2;
/// The misc channel.
pub const MISC: u8 = 3;
/// Misc `SET_BY_NAME`: `[0, group NUL name NUL, type, value]`.
pub const MISC_SET_BY_NAME: u8 = 0;
/// Misc `GET_EXTENDED_TYPE_V2`: `[7, id u16]`, answered `[7, id u16, status, type]`.
pub const MISC_GET_EXTENDED_TYPE: u8 = 7;

/// The ground's read of parameter `id`.
pub fn read_request(id: u16) -> Packet {
    Packet::new(Port::Param, READ, id.to_le_bytes().to_vec())
}

/// The ground's write of `value` (already in the parameter's type) to parameter `id`, as
/// cflib's `set_value` sends it.
pub fn write_request(id: u16, value: &[u8]) -> Packet {
    let mut d = id.to_le_bytes().to_vec();
    d.extend_from_slice(value);
    Packet::new(Port::Param, WRITE, d)
}

/// A parameter request as the vehicle reads it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Request {
    /// read `id`
    Read(u16),
    /// write these bytes to `id`
    Write(u16, Vec<u8>),
    /// set a parameter by its name (`group.name`), a type byte and the value
    SetByName {
        /// `group.name`
        name: String,
        /// its type byte
        type_byte: u8,
        /// the value's bytes
        value: Vec<u8>,
    },
    /// the extended type of `id` (persistent storage)
    ExtendedType(u16),
}

/// The parameter request a packet carries (TOC requests are [`crate::toc`]'s).
pub fn decode_request(p: &Packet) -> Result<Request, CrtpError> {
    if p.port != Port::Param as u8 {
        return Err(CrtpError::Kind("param request"));
    }
    let mut r = Reader::new(&p.data, "param request");
    match p.channel {
        READ => Ok(Request::Read(r.u16()?)),
        WRITE => Ok(Request::Write(r.u16()?, r.rest().to_vec())),
        MISC => match r.u8()? {
            MISC_SET_BY_NAME => {
                let rest = r.rest();
                let mut zeros = rest
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| **b == 0)
                    .map(|(i, _)| i);
                let (Some(z1), Some(z2)) = (zeros.next(), zeros.next()) else {
                    return Err(CrtpError::Name);
                };
                let group = std::str::from_utf8(&rest[..z1]).map_err(|_| CrtpError::Name)?;
                let name = std::str::from_utf8(&rest[z1 + 1..z2]).map_err(|_| CrtpError::Name)?;
                let type_byte = *rest.get(z2 + 1).ok_or(CrtpError::Name)?;
                Ok(Request::SetByName {
                    name: format!("{group}.{name}"),
                    type_byte,
                    value: rest[z2 + 2..].to_vec(),
                })
            }
            MISC_GET_EXTENDED_TYPE => Ok(Request::ExtendedType(r.u16()?)),
            _ => Err(CrtpError::Kind("param misc command")),
        },
        _ => Err(CrtpError::Kind("param request")),
    }
}

/// The vehicle's answer to a read: `[id, status 0, value]`.
pub fn read_answer(id: u16, value: &[u8]) -> Packet {
    let mut d = id.to_le_bytes().to_vec();
    d.push(0);
    d.extend_from_slice(value);
    Packet::new(Port::Param, READ, d)
}

/// The vehicle's answer to a write: the request's bytes (the firmware echoes them).
pub fn write_answer(id: u16, value: &[u8]) -> Packet {
    let mut p = write_request(id, value);
    p.channel = WRITE;
    p
}

/// `(id, value bytes)` of a read or write answer.
pub fn decode_answer(p: &Packet) -> Option<(u16, &[u8])> {
    if p.port != Port::Param as u8 || p.data.len() < 2 {
        return None;
    }
    let id = u16::from_le_bytes([p.data[0], p.data[1]]);
    match p.channel {
        READ => p.data.get(3..).map(|v| (id, v)),
        WRITE => Some((id, &p.data[2..])),
        _ => None,
    }
}

/// The vehicle's answer to a set-by-name: the request's command, group and name, and an
/// errno (`0`: done, `ENOENT` 2: no such parameter, `EACCES` 13: read only).
pub fn set_by_name_answer(name: &str, errno: u8) -> Packet {
    let (group, n) = name.split_once('.').unwrap_or((name, ""));
    let mut d = vec![MISC_SET_BY_NAME];
    d.extend_from_slice(group.as_bytes());
    d.push(0);
    d.extend_from_slice(n.as_bytes());
    d.push(0);
    d.push(errno);
    Packet::new(Port::Param, MISC, d)
}

/// The firmware's refusal of a read or write (`paramReadProcess`, `paramWriteProcess`):
/// `[id, errno]` on the request's channel (`ENOENT` 2: no such parameter).
pub fn refusal(channel: u8, id: u16, errno: u8) -> Packet {
    let mut d = id.to_le_bytes().to_vec();
    d.push(errno);
    Packet::new(Port::Param, channel & 0x03, d)
}

/// The firmware's refusal of an extended-type query: `[7, id, errno]`.
pub fn extended_type_refusal(id: u16, errno: u8) -> Packet {
    let mut d = vec![MISC_GET_EXTENDED_TYPE];
    d.extend_from_slice(&id.to_le_bytes());
    d.push(errno);
    Packet::new(Port::Param, MISC, d)
}

/// The vehicle's answer to an extended-type query: `[7, id, status 0, type]` (type 1:
/// persistent).
pub fn extended_type_answer(id: u16, ext: u8) -> Packet {
    let mut d = vec![MISC_GET_EXTENDED_TYPE];
    d.extend_from_slice(&id.to_le_bytes());
    d.extend_from_slice(&[0, ext]);
    Packet::new(Port::Param, MISC, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_and_writes_are_cflibs_and_the_firmwares() {
        // cflib's set_value('commander.enHighLevel', '1') with the param at id 0
        let w = write_request(0, &[1]);
        assert_eq!(w.to_bytes(), vec![0x2E, 0, 0, 1]);
        assert_eq!(decode_request(&w), Ok(Request::Write(0, vec![1])));
        assert_eq!(decode_answer(&write_answer(0, &[1])), Some((0, &[1u8][..])));
        assert_eq!(read_request(4).to_bytes(), vec![0x2D, 4, 0]);
        let a = read_answer(4, &30000u16.to_le_bytes());
        assert_eq!(a.data, vec![4, 0, 0, 0x30, 0x75]);
        assert_eq!(decode_answer(&a), Some((4, &[0x30u8, 0x75][..])));
        // cflib's set_value_raw('commander.enHighLevel', 0x08, 1)
        let mut by_name = vec![0x2F, 0];
        by_name.extend_from_slice(b"commander\0enHighLevel\0");
        by_name.extend_from_slice(&[8, 1]);
        let p = Packet::from_bytes(&by_name).unwrap();
        assert_eq!(
            decode_request(&p),
            Ok(Request::SetByName {
                name: "commander.enHighLevel".into(),
                type_byte: 8,
                value: vec![1]
            })
        );
        // the firmware's answer: the command, group and name, then the errno
        let answer = [&by_name[1..by_name.len() - 2], &[0]].concat();
        assert_eq!(set_by_name_answer("commander.enHighLevel", 0).data, answer);
        assert_eq!(extended_type_answer(4, 1).data, vec![7, 4, 0, 0, 1]);
        assert_eq!(refusal(READ, 9, 2).to_bytes(), vec![0x2D, 9, 0, 2]);
        assert_eq!(extended_type_refusal(9, 2).data, vec![7, 9, 0, 2]);
    }
}
