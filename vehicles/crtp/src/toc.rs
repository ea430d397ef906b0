//! The tables of contents (v2) of the log and parameter subsystems: the vehicle lists its
//! variables by id, type, group and name, and the ground asks for each entry once. The
//! formats are the firmware's `log.c` and `param_logic.c` (`CMD_TOC_INFO_V2`,
//! `CMD_TOC_ITEM_V2`), as cflib's `TocFetcher` reads them.

use crate::packet::{Packet, Port};
use crate::{CrtpError, Reader};

/// The TOC channel of the log and param ports.
pub const CHANNEL: u8 = 0;
/// `CMD_TOC_ITEM_V2`: `[2, id u16]`
pub const ITEM_V2: u8 = 2;
/// `CMD_TOC_INFO_V2`: `[3]`
pub const INFO_V2: u8 = 3;

/// Which subsystem a TOC is of: the two differ in their type codes and in the info
/// answer (the log's adds its block limits).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Subsystem {
    /// port 5
    Log,
    /// port 2
    Param,
}

impl Subsystem {
    fn port(self) -> Port {
        match self {
            Subsystem::Log => Port::Log,
            Subsystem::Param => Port::Param,
        }
    }
}

/// A variable's type. The wire codes differ between the subsystems ([`VarType::code`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    /// uint8_t
    U8,
    /// uint16_t
    U16,
    /// uint32_t
    U32,
    /// int8_t
    I8,
    /// int16_t
    I16,
    /// int32_t
    I32,
    /// float
    F32,
}

/// The log subsystem's type codes (`log.c`, cflib `LogTocElement.types`).
const LOG_TYPES: &[(u8, VarType)] = &[
    (1, VarType::U8),
    (2, VarType::U16),
    (3, VarType::U32),
    (4, VarType::I8),
    (5, VarType::I16),
    (6, VarType::I32),
    (7, VarType::F32),
];
/// The parameter subsystem's type codes, the low nibble of the type byte (`param.h`,
/// cflib `ParamTocElement.types`).
const PARAM_TYPES: &[(u8, VarType)] = &[
    (0x08, VarType::U8),
    (0x09, VarType::U16),
    (0x0A, VarType::U32),
    (0x00, VarType::I8),
    (0x01, VarType::I16),
    (0x02, VarType::I32),
    (0x06, VarType::F32),
];

/// A parameter's type byte's flag: read only.
pub const PARAM_READ_ONLY: u8 = 0x40;
/// A parameter's type byte's flag: a core parameter (kept across firmware releases).
pub const PARAM_CORE: u8 = 0x20;

impl VarType {
    /// Its code in `sub`'s TOC and log blocks.
    pub fn code(self, sub: Subsystem) -> u8 {
        let table = match sub {
            Subsystem::Log => LOG_TYPES,
            Subsystem::Param => PARAM_TYPES,
        };
        table
            .iter()
            .find(|(_, t)| *t == self)
            .map_or(0, |(c, _)| *c)
    }

    /// The type of a code of `sub` (a param type byte's flags ignored).
    pub fn from_code(code: u8, sub: Subsystem) -> Option<Self> {
        let (table, code) = match sub {
            Subsystem::Log => (LOG_TYPES, code & 0x0F),
            Subsystem::Param => (PARAM_TYPES, code & 0x0F),
        };
        table.iter().find(|(c, _)| *c == code).map(|(_, t)| *t)
    }

    /// Its size in bytes.
    pub fn size(self) -> usize {
        match self {
            VarType::U8 | VarType::I8 => 1,
            VarType::U16 | VarType::I16 => 2,
            VarType::U32 | VarType::I32 | VarType::F32 => 4,
        }
    }

    /// `x` in this type, little-endian (an integer type rounds and saturates).
    pub fn encode(self, x: f64) -> Vec<u8> {
        match self {
            VarType::U8 => vec![x.round().clamp(0.0, 255.0) as u8],
            VarType::U16 => (x.round().clamp(0.0, 65535.0) as u16)
                .to_le_bytes()
                .to_vec(),
            VarType::U32 => (x.round().clamp(0.0, u32::MAX as f64) as u32)
                .to_le_bytes()
                .to_vec(),
            VarType::I8 => vec![x.round().clamp(-128.0, 127.0) as i8 as u8],
            VarType::I16 => (x.round().clamp(-32768.0, 32767.0) as i16)
                .to_le_bytes()
                .to_vec(),
            VarType::I32 => (x.round().clamp(i32::MIN as f64, i32::MAX as f64) as i32)
                .to_le_bytes()
                .to_vec(),
            VarType::F32 => (x as f32).to_le_bytes().to_vec(),
        }
    }

    /// The value at the start of `b`, if it holds one.
    pub fn decode(self, b: &[u8]) -> Option<f64> {
        let b = b.get(..self.size())?;
        Some(match self {
            VarType::U8 => f64::from(b[0]),
            VarType::I8 => f64::from(b[0] as i8),
            VarType::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
            VarType::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            VarType::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            VarType::I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            VarType::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        })
    }
}

/// One TOC entry.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Item {
    /// its id, the index in the TOC
    pub id: u16,
    /// its type byte as sent (a param's with its flags)
    pub type_byte: u8,
    /// `stateEstimate`
    pub group: String,
    /// `x`
    pub name: String,
}

impl Item {
    /// `group.name`, as cflib names a variable.
    pub fn full_name(&self) -> String {
        format!("{}.{}", self.group, self.name)
    }
}

/// A TOC's size and checksum (and the log's limits).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Info {
    /// how many entries
    pub count: u16,
    /// the TOC's checksum (cflib caches TOCs by it)
    pub crc: u32,
    /// log only: the most blocks and the most variables in all blocks
    pub limits: Option<(u8, u8)>,
}

/// The ground's request for the TOC's info.
pub fn info_request(sub: Subsystem) -> Packet {
    Packet::new(sub.port(), CHANNEL, vec![INFO_V2])
}

/// The ground's request for entry `id`.
pub fn item_request(sub: Subsystem, id: u16) -> Packet {
    let mut d = vec![ITEM_V2];
    d.extend_from_slice(&id.to_le_bytes());
    Packet::new(sub.port(), CHANNEL, d)
}

/// A TOC request as the vehicle reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// [`info_request`]
    Info,
    /// [`item_request`]
    Item(u16),
}

/// The TOC request a packet on `sub`'s TOC channel carries.
pub fn decode_request(sub: Subsystem, p: &Packet) -> Result<Request, CrtpError> {
    if !p.is(sub.port(), CHANNEL) {
        return Err(CrtpError::Kind("TOC request"));
    }
    let mut r = Reader::new(&p.data, "TOC request");
    match r.u8()? {
        INFO_V2 => Ok(Request::Info),
        ITEM_V2 => Ok(Request::Item(r.u16()?)),
        _ => Err(CrtpError::Kind("TOC v2 request")),
    }
}

/// The vehicle's info answer: `[3, count, crc]` and, for the log, its limits.
pub fn info_answer(sub: Subsystem, info: &Info) -> Packet {
    let mut d = vec![INFO_V2];
    d.extend_from_slice(&info.count.to_le_bytes());
    d.extend_from_slice(&info.crc.to_le_bytes());
    if let (Subsystem::Log, Some((blocks, ops))) = (sub, info.limits) {
        d.extend_from_slice(&[blocks, ops]);
    }
    Packet::new(sub.port(), CHANNEL, d)
}

/// The vehicle's item answer: `[2, id, type, group NUL name NUL]`.
pub fn item_answer(sub: Subsystem, item: &Item) -> Packet {
    let mut d = vec![ITEM_V2];
    d.extend_from_slice(&item.id.to_le_bytes());
    d.push(item.type_byte);
    d.extend_from_slice(item.group.as_bytes());
    d.push(0);
    d.extend_from_slice(item.name.as_bytes());
    d.push(0);
    Packet::new(sub.port(), CHANNEL, d)
}

/// An answer as the ground reads it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Answer {
    /// to [`info_request`]
    Info(Info),
    /// to [`item_request`]
    Item(Item),
}

/// The TOC answer a packet carries.
pub fn decode_answer(sub: Subsystem, p: &Packet) -> Result<Answer, CrtpError> {
    if !p.is(sub.port(), CHANNEL) {
        return Err(CrtpError::Kind("TOC answer"));
    }
    let mut r = Reader::new(&p.data, "TOC answer");
    match r.u8()? {
        INFO_V2 => {
            let count = r.u16()?;
            let crc = r.u32()?;
            let limits = match sub {
                Subsystem::Log => Some((r.u8()?, r.u8()?)),
                Subsystem::Param => None,
            };
            Ok(Answer::Info(Info { count, crc, limits }))
        }
        ITEM_V2 => {
            let id = r.u16()?;
            let type_byte = r.u8()?;
            let mut parts = r.rest().split(|b| *b == 0);
            let text = |b: Option<&[u8]>| {
                b.and_then(|b| std::str::from_utf8(b).ok())
                    .map(str::to_string)
                    .ok_or(CrtpError::Name)
            };
            let group = text(parts.next())?;
            let name = text(parts.next())?;
            if parts.next().is_none() {
                return Err(CrtpError::Name);
            }
            Ok(Answer::Item(Item {
                id,
                type_byte,
                group,
                name,
            }))
        }
        _ => Err(CrtpError::Kind("TOC v2 answer")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_and_infos_round_trip_in_the_firmwares_bytes() {
        let item = Item {
            id: 6,
            type_byte: VarType::F32.code(Subsystem::Log),
            group: "pm".into(),
            name: "vbat".into(),
        };
        let a = item_answer(Subsystem::Log, &item);
        // what the firmware sends for pm.vbat at id 6
        assert_eq!(
            a.data,
            vec![2, 6, 0, 7, b'p', b'm', 0, b'v', b'b', b'a', b't', 0]
        );
        assert_eq!(decode_answer(Subsystem::Log, &a), Ok(Answer::Item(item)));
        let info = Info {
            count: 8,
            crc: 0x1234_5678,
            limits: Some((16, 128)),
        };
        let a = info_answer(Subsystem::Log, &info);
        assert_eq!(a.data.len(), 9);
        assert_eq!(decode_answer(Subsystem::Log, &a), Ok(Answer::Info(info)));
        let p = Info {
            count: 6,
            crc: 1,
            limits: None,
        };
        assert_eq!(info_answer(Subsystem::Param, &p).data.len(), 7);
        assert_eq!(
            item_request(Subsystem::Param, 258).to_bytes(),
            vec![0x2C, 2, 2, 1]
        );
        assert_eq!(
            decode_request(Subsystem::Param, &item_request(Subsystem::Param, 258)),
            Ok(Request::Item(258))
        );
        assert_eq!(
            VarType::from_code(0x28, Subsystem::Param),
            Some(VarType::U8)
        );
        assert_eq!(
            VarType::from_code(0x06 | PARAM_CORE, Subsystem::Param),
            Some(VarType::F32)
        );
        assert_eq!(
            VarType::U16.decode(&VarType::U16.encode(30000.0)),
            Some(30000.0)
        );
    }
}
