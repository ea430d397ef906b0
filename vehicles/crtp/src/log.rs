//! Log blocks (port 5): the ground asks the vehicle to send a block of variables at a
//! period, and the vehicle sends each block's values with its timestamp. The formats are
//! the firmware's `log.c` (`CMD_CREATE_BLOCK_V2` and the rest), as cflib's `LogConfig`
//! sends them.

use crate::packet::{Packet, Port, MAX_DATA};
use crate::toc::{Subsystem, VarType};
use crate::{CrtpError, Reader};

/// The control channel: blocks are made, started and stopped here.
pub const CONTROL: u8 = 1;
/// The data channel: the blocks' values.
pub const DATA: u8 = 2;

/// `CMD_DELETE_BLOCK`
pub const DELETE_BLOCK: u8 = 2;
/// `CMD_START_LOGGING`: `[3, block, period in 10 ms]`
pub const START: u8 = 3;
/// `CMD_STOP_LOGGING`
pub const STOP: u8 = 4;
/// `CMD_RESET_LOGGING`: every block deleted (cflib sends it at connection)
pub const RESET: u8 = 5;
/// `CMD_CREATE_BLOCK_V2`: `[6, block, (type, id u16)...]`
pub const CREATE_BLOCK_V2: u8 = 6;
/// `CMD_APPEND_BLOCK_V2`
pub const APPEND_BLOCK_V2: u8 = 7;

/// The most value bytes in one block: a data packet's 30 less the block id and the
/// three timestamp bytes (cflib refuses a larger `LogConfig`).
pub const MAX_BLOCK_BYTES: usize = MAX_DATA - 4;

/// The most variables one create or append packet lists: `2 + 3 k <= 30`.
pub const MAX_VARS_PER_PACKET: usize = (MAX_DATA - 2) / 3;

/// A control command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Control {
    /// a new block of these variables (TOC ids), each sent as its type
    Create {
        /// the block id (the ground chooses it)
        block: u8,
        /// `(type, id)` per variable
        vars: Vec<(VarType, u16)>,
    },
    /// more variables for a block
    Append {
        /// the block
        block: u8,
        /// `(type, id)` per variable
        vars: Vec<(VarType, u16)>,
    },
    /// delete a block
    Delete(u8),
    /// send a block every `period_10ms` times 10 ms
    Start {
        /// the block
        block: u8,
        /// in 10 ms
        period_10ms: u8,
    },
    /// stop sending a block
    Stop(u8),
    /// delete every block
    Reset,
}

/// The command's packet: cflib's (`LogConfig.create`, `start`, `stop`, `delete`, and the
/// reset of `Log.refresh_toc`). A variable is stored and fetched as its own type (the
/// type byte `type | type << 4`). `Err` when a block's values would not fit a packet.
pub fn encode(c: &Control) -> Result<Packet, CrtpError> {
    let vars = |d: &mut Vec<u8>, vs: &[(VarType, u16)]| -> Result<(), CrtpError> {
        // cflib splits more than 9 variables over a create and appends; the ground side
        // here makes blocks of at most 9, one packet each
        if vs.len() > MAX_VARS_PER_PACKET {
            return Err(CrtpError::Range {
                what: "a log block's variables",
                value: vs.len() as f64,
                field: "9 variables of one create or append packet",
            });
        }
        let bytes: usize = vs.iter().map(|(t, _)| t.size()).sum();
        if bytes > MAX_BLOCK_BYTES {
            return Err(CrtpError::Range {
                what: "a log block's bytes",
                value: bytes as f64,
                field: "26 value bytes of a data packet",
            });
        }
        for (t, id) in vs {
            let code = t.code(Subsystem::Log);
            d.push(code | (code << 4));
            d.extend_from_slice(&id.to_le_bytes());
        }
        Ok(())
    };
    let d = match c {
        Control::Create { block, vars: vs } => {
            let mut d = vec![CREATE_BLOCK_V2, *block];
            vars(&mut d, vs)?;
            d
        }
        Control::Append { block, vars: vs } => {
            let mut d = vec![APPEND_BLOCK_V2, *block];
            vars(&mut d, vs)?;
            d
        }
        Control::Delete(b) => vec![DELETE_BLOCK, *b],
        Control::Start { block, period_10ms } => vec![START, *block, *period_10ms],
        Control::Stop(b) => vec![STOP, *b],
        Control::Reset => vec![RESET],
    };
    Ok(Packet::new(Port::Log, CONTROL, d))
}

/// The control command a packet carries. A variable's type is its *fetch* type (the type
/// byte's low nibble, cflib's `fetch_as`): the vehicle reads the variable as its TOC type
/// and sends it converted to this one (the firmware's `logRunBlock`), which is what cflib
/// unpacks.
pub fn decode(p: &Packet) -> Result<Control, CrtpError> {
    if !p.is(Port::Log, CONTROL) {
        return Err(CrtpError::Kind("log control"));
    }
    let mut r = Reader::new(&p.data, "log control");
    let vars = |rest: &[u8]| -> Result<Vec<(VarType, u16)>, CrtpError> {
        rest.chunks(3)
            .map(|c| match c {
                [t, lo, hi] => VarType::from_code(t & 0x0F, Subsystem::Log)
                    .map(|ty| (ty, u16::from_le_bytes([*lo, *hi])))
                    .ok_or(CrtpError::Kind("log variable type")),
                _ => Err(CrtpError::Kind("log variable")),
            })
            .collect()
    };
    Ok(match r.u8()? {
        CREATE_BLOCK_V2 => Control::Create {
            block: r.u8()?,
            vars: vars(r.rest())?,
        },
        APPEND_BLOCK_V2 => Control::Append {
            block: r.u8()?,
            vars: vars(r.rest())?,
        },
        DELETE_BLOCK => Control::Delete(r.u8()?),
        START => Control::Start {
            block: r.u8()?,
            period_10ms: r.u8()?,
        },
        STOP => Control::Stop(r.u8()?),
        RESET => Control::Reset,
        _ => return Err(CrtpError::Kind("log control command")),
    })
}

/// The vehicle's answer to a control command: the command, its block (0 for a reset)
/// and an errno (`0`: done; `ENOENT` 2: no such variable or block, `E2BIG` 7: too big,
/// `EEXIST` 17: the block exists, `ENOMEM` 12: no room).
pub fn answer(c: &Control, errno: u8) -> Packet {
    let (cmd, block) = match c {
        Control::Create { block, .. } => (CREATE_BLOCK_V2, *block),
        Control::Append { block, .. } => (APPEND_BLOCK_V2, *block),
        Control::Delete(b) => (DELETE_BLOCK, *b),
        Control::Start { block, .. } => (START, *block),
        Control::Stop(b) => (STOP, *b),
        Control::Reset => (RESET, 0),
    };
    Packet::new(Port::Log, CONTROL, vec![cmd, block, errno])
}

/// The answer to a control packet by its bytes: for a command [`decode`] does not take
/// (the v1 create and append, `ENOEXEC` in current firmware), `[cmd, block, errno]`.
pub fn answer_to(cmd: u8, block: u8, errno: u8) -> Packet {
    Packet::new(Port::Log, CONTROL, vec![cmd, block, errno])
}

/// `(command, block, errno)` of a control answer.
pub fn decode_answer(p: &Packet) -> Option<(u8, u8, u8)> {
    (p.is(Port::Log, CONTROL) && p.data.len() >= 3).then(|| (p.data[0], p.data[1], p.data[2]))
}

/// A block's values as the vehicle sends them: `[block, timestamp (ms, 3 bytes LE),
/// values...]`, each value already in its type's bytes.
pub fn data(block: u8, timestamp_ms: u32, values: &[u8]) -> Packet {
    let mut d = vec![block];
    d.extend_from_slice(&timestamp_ms.to_le_bytes()[..3]);
    d.extend_from_slice(values);
    Packet::new(Port::Log, DATA, d)
}

/// `(block, timestamp ms, values)` of a data packet.
pub fn decode_data(p: &Packet) -> Result<(u8, u32, &[u8]), CrtpError> {
    if !p.is(Port::Log, DATA) {
        return Err(CrtpError::Kind("log data"));
    }
    if p.data.len() < 4 {
        return Err(CrtpError::Short {
            kind: "log data",
            len: p.data.len(),
            need: 4,
        });
    }
    let ts = u32::from_le_bytes([p.data[1], p.data[2], p.data[3], 0]);
    Ok((p.data[0], ts, &p.data[4..]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_are_cflibs_and_round_trip() {
        let state = Control::Create {
            block: 1,
            vars: (0..6).map(|id| (VarType::F32, id)).collect(),
        };
        // cflib's LogConfig of the six stateEstimate floats at TOC ids 0 to 5
        let p = encode(&state).unwrap();
        assert_eq!(
            p.to_bytes(),
            vec![
                0x5D, 6, 1, 0x77, 0, 0, 0x77, 1, 0, 0x77, 2, 0, 0x77, 3, 0, 0x77, 4, 0, 0x77, 5, 0
            ]
        );
        assert_eq!(decode(&p).unwrap(), state);
        let start = Control::Start {
            block: 1,
            period_10ms: 10,
        };
        assert_eq!(encode(&start).unwrap().to_bytes(), vec![0x5D, 3, 1, 10]);
        assert_eq!(encode(&Control::Reset).unwrap().to_bytes(), vec![0x5D, 5]);
        assert_eq!(decode_answer(&answer(&start, 0)), Some((3, 1, 0)));
        let seven = Control::Create {
            block: 2,
            vars: (0..7).map(|id| (VarType::F32, id)).collect(),
        };
        assert!(encode(&seven).is_err());
        let ten_bytes = Control::Create {
            block: 3,
            vars: (0..10).map(|id| (VarType::U8, id)).collect(),
        };
        assert!(matches!(
            encode(&ten_bytes),
            Err(CrtpError::Range {
                what: "a log block's variables",
                ..
            })
        ));
        // fetched as another type than stored: the fetch type is what is sent
        let fp = Packet::from_bytes(&[0x5D, 6, 3, 0x72, 7, 0]).unwrap();
        assert_eq!(
            decode(&fp).unwrap(),
            Control::Create {
                block: 3,
                vars: vec![(VarType::U16, 7)]
            }
        );
        assert_eq!(answer_to(0, 1, 8).data, vec![0, 1, 8]);
        let d = data(2, 123_456, &3.7f32.to_le_bytes());
        assert_eq!(d.data, vec![2, 0x40, 0xE2, 0x01, 0xCD, 0xCC, 0x6C, 0x40]);
        let (b, ts, v) = decode_data(&d).unwrap();
        assert_eq!(
            (b, ts, VarType::F32.decode(v).map(|x| x as f32)),
            (2, 123_456, Some(3.7))
        );
    }
}
