//! The connection to one Crazyflie as a state machine: what the ground asks, in order,
//! and what it learns. [`Connect::step`] takes the packets that came since the last step
//! and the time, and returns the packets to send; once [`Connect::done`], the vehicle's
//! variables are known and its two log blocks stream.
//!
//! The order is cflib's (`Crazyflie.open_link`, docs/crazyflie.md): the platform's
//! protocol version (12 or later: the supervisor's port), the log TOC (v2), the parameter
//! TOC (v2), then `commander.enHighLevel = 1` where the firmware still has it (a no-op
//! since 2024, kept for older firmware), a log reset, and the blocks: `stateEstimate.x`,
//! `y`, `z`, `vx`, `vy`, `vz` at the setpoint rate (24 of a block's 26 bytes) and `pm.vbat`
//! at 2 Hz. Requests go one at a time; a request unanswered for [`RESEND`] is sent again
//! (the radio loses packets; cflib's UDP driver never resends, this side does on every
//! link).

use crtp::log::{self as clog, Control};
use crtp::toc::{self, Answer, Subsystem, VarType};
use crtp::{param, platform, Packet};

/// A request unanswered this long is sent again, s.
pub const RESEND: f64 = 0.25;
/// The vehicle's protocol version must be at least this (the supervisor's port for
/// arming and the emergency stop, firmware 2024.10 and later).
pub const MIN_PROTOCOL: u8 = 12;
/// The log block of the estimate.
pub const STATE_BLOCK: u8 = 1;
/// The log block of the battery.
pub const BATTERY_BLOCK: u8 = 2;
/// The battery block's period, in 10 ms: 2 Hz.
pub const BATTERY_PERIOD_10MS: u8 = 50;
/// The estimate's variables, in block order.
pub const STATE_VARS: [&str; 6] = [
    "stateEstimate.x",
    "stateEstimate.y",
    "stateEstimate.z",
    "stateEstimate.vx",
    "stateEstimate.vy",
    "stateEstimate.vz",
];
/// The battery's variable.
pub const VBAT: &str = "pm.vbat";
/// The supervisor's state bits, logged with the battery where the firmware has them
/// (flying, locked, tumbled: docs/crazyflie.md "The flight sequence").
pub const SUPERVISOR_INFO: &str = "supervisor.info";

/// Why a connection failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConnectError {
    /// an old firmware
    #[error("the vehicle speaks CRTP protocol {0}, and flying it needs {MIN_PROTOCOL} or later (firmware 2024.10 and later): update its firmware (cfloader, or the Crazyflie client's bootloader)")]
    OldFirmware(u8),
    /// a variable the sequence reads is not in the log TOC
    #[error("the vehicle's log has no {0}: its firmware lacks the state estimator's or the power manager's log group")]
    NoVariable(&'static str),
    /// the vehicle refused a log block
    #[error("the vehicle refused log block {block} (errno {errno})")]
    Block {
        /// the block
        block: u8,
        /// its errno
        errno: u8,
    },
}

/// Where the connection is.
#[derive(Debug, Clone, PartialEq)]
enum Stage {
    /// the protocol version
    Protocol,
    /// a TOC's info, then its items
    Toc {
        sub: Subsystem,
        count: Option<u16>,
        next: u16,
    },
    /// the parameter write of `commander.enHighLevel`
    HighLevel(u16),
    /// the log reset
    Reset,
    /// a block's creation, then its start
    Block {
        block: u8,
        created: bool,
    },
    /// the first values of both blocks
    FirstValues,
    Done,
}

/// The TOC ids of the variables the sequence reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ids {
    /// the estimate's six floats
    pub state: [u16; 6],
    /// `pm.vbat`
    pub vbat: u16,
    /// `supervisor.info`, where the firmware logs it (uint16)
    pub info: Option<u16>,
}

/// One vehicle's connection.
#[derive(Debug, Clone)]
pub struct Connect {
    stage: Stage,
    /// when the request in flight was sent
    sent: Option<f64>,
    /// log and param TOCs, by full name
    log: Vec<toc::Item>,
    params: Vec<toc::Item>,
    protocol: Option<u8>,
    ids: Option<Ids>,
    /// the estimate's period, in 10 ms
    state_period: u8,
    heard_state: bool,
    heard_battery: bool,
}

impl Connect {
    /// A connection that streams the estimate every `state_period_10ms` times 10 ms.
    pub fn new(state_period_10ms: u8) -> Self {
        Self {
            stage: Stage::Protocol,
            sent: None,
            log: Vec::new(),
            params: Vec::new(),
            protocol: None,
            ids: None,
            state_period: state_period_10ms.max(1),
            heard_state: false,
            heard_battery: false,
        }
    }

    /// The connection is made: both blocks stream.
    pub fn done(&self) -> bool {
        self.stage == Stage::Done
    }

    /// What the connection is doing, for the messages of a timeout.
    pub fn stage(&self) -> String {
        match &self.stage {
            Stage::Protocol => "asking for its protocol version".into(),
            Stage::Toc { sub, count, next } => format!(
                "reading its {} TOC ({next} of {})",
                if *sub == Subsystem::Log {
                    "log"
                } else {
                    "parameter"
                },
                count.map_or("?".to_string(), |c| c.to_string())
            ),
            Stage::HighLevel(_) => "setting commander.enHighLevel".into(),
            Stage::Reset => "resetting its log".into(),
            Stage::Block { block, .. } => format!("starting log block {block}"),
            Stage::FirstValues => "waiting for its first estimate and battery values".into(),
            Stage::Done => "connected".into(),
        }
    }

    /// Makes the log blocks again (the reset, both blocks, their first values), with the
    /// ids already read: the firmware deletes every block after a radio gap of a second.
    pub fn relog(&mut self) {
        if self.ids.is_some() {
            self.stage = Stage::Reset;
            self.sent = None;
            self.heard_state = false;
            self.heard_battery = false;
        }
    }

    /// The vehicle's protocol version, once it said.
    pub fn protocol(&self) -> Option<u8> {
        self.protocol
    }

    /// The ids of the variables, once the log TOC was read.
    pub fn ids(&self) -> Option<Ids> {
        self.ids
    }

    /// How many log variables and parameters the vehicle listed.
    pub fn toc_sizes(&self) -> (usize, usize) {
        (self.log.len(), self.params.len())
    }

    /// One step at `now` on the packets that came in; the packets to send.
    pub fn step(&mut self, now: f64, inbox: &[Packet]) -> Result<Vec<Packet>, ConnectError> {
        let mut answered = false;
        for p in inbox {
            answered |= self.absorb(p)?;
        }
        if self.stage == Stage::FirstValues && self.heard_state && self.heard_battery {
            self.stage = Stage::Done;
        }
        if self.stage == Stage::Done || self.stage == Stage::FirstValues {
            return Ok(Vec::new());
        }
        let due = answered || self.sent.is_none_or(|t| now - t >= RESEND);
        if !due {
            return Ok(Vec::new());
        }
        self.sent = Some(now);
        Ok(vec![self.request()?])
    }

    /// The request of the current stage.
    fn request(&self) -> Result<Packet, ConnectError> {
        Ok(match &self.stage {
            Stage::Protocol => platform::protocol_request(),
            Stage::Toc {
                sub, count: None, ..
            } => toc::info_request(*sub),
            Stage::Toc { sub, next, .. } => toc::item_request(*sub, *next),
            Stage::HighLevel(id) => param::write_request(*id, &[1]),
            Stage::Reset => clog::encode(&Control::Reset).expect("a reset fits"),
            Stage::Block { block, created } => {
                let ids = self.ids.expect("the log TOC was read before the blocks");
                let c = match (*block, *created) {
                    (STATE_BLOCK, false) => Control::Create {
                        block: STATE_BLOCK,
                        vars: ids.state.iter().map(|id| (VarType::F32, *id)).collect(),
                    },
                    (STATE_BLOCK, true) => Control::Start {
                        block: STATE_BLOCK,
                        period_10ms: self.state_period,
                    },
                    (_, false) => Control::Create {
                        block: BATTERY_BLOCK,
                        vars: std::iter::once((VarType::F32, ids.vbat))
                            .chain(ids.info.map(|i| (VarType::U16, i)))
                            .collect(),
                    },
                    (_, true) => Control::Start {
                        block: BATTERY_BLOCK,
                        period_10ms: BATTERY_PERIOD_10MS,
                    },
                };
                clog::encode(&c).expect("six floats fit a block")
            }
            Stage::FirstValues | Stage::Done => unreachable!("no request once the blocks run"),
        })
    }

    /// Takes one packet in; whether it answered the request in flight.
    fn absorb(&mut self, p: &Packet) -> Result<bool, ConnectError> {
        if let Ok((block, _, _)) = clog::decode_data(p) {
            self.heard_state |= block == STATE_BLOCK;
            self.heard_battery |= block == BATTERY_BLOCK;
            return Ok(false);
        }
        match self.stage.clone() {
            Stage::Protocol => {
                let Some(v) = platform::decode_protocol_answer(p) else {
                    return Ok(false);
                };
                self.protocol = Some(v);
                if v < MIN_PROTOCOL {
                    return Err(ConnectError::OldFirmware(v));
                }
                self.stage = Stage::Toc {
                    sub: Subsystem::Log,
                    count: None,
                    next: 0,
                };
                Ok(true)
            }
            Stage::Toc { sub, count, next } => {
                let Ok(a) = toc::decode_answer(sub, p) else {
                    return Ok(false);
                };
                match (a, count) {
                    (Answer::Info(info), None) => {
                        self.stage = Stage::Toc {
                            sub,
                            count: Some(info.count),
                            next: 0,
                        };
                    }
                    (Answer::Item(item), Some(c)) if item.id == next => {
                        match sub {
                            Subsystem::Log => self.log.push(item),
                            Subsystem::Param => self.params.push(item),
                        }
                        self.stage = Stage::Toc {
                            sub,
                            count: Some(c),
                            next: next + 1,
                        };
                    }
                    _ => return Ok(false),
                }
                if let Stage::Toc {
                    count: Some(c),
                    next,
                    ..
                } = self.stage
                {
                    if next >= c {
                        self.toc_read(sub)?;
                    }
                }
                Ok(true)
            }
            Stage::HighLevel(id) => match param::decode_answer(p) {
                Some((got, _)) if got == id && p.channel == param::WRITE => {
                    self.stage = Stage::Reset;
                    Ok(true)
                }
                _ => Ok(false),
            },
            Stage::Reset => match clog::decode_answer(p) {
                Some((clog::RESET, _, _)) => {
                    self.stage = Stage::Block {
                        block: STATE_BLOCK,
                        created: false,
                    };
                    Ok(true)
                }
                _ => Ok(false),
            },
            Stage::Block { block, created } => {
                let want = if created {
                    clog::START
                } else {
                    clog::CREATE_BLOCK_V2
                };
                match clog::decode_answer(p) {
                    // EEXIST on a create: the block is there (a resent create)
                    Some((cmd, b, errno)) if cmd == want && b == block => {
                        if errno != 0 && !(cmd == clog::CREATE_BLOCK_V2 && errno == 17) {
                            return Err(ConnectError::Block { block, errno });
                        }
                        self.stage = match (block, created) {
                            (_, false) => Stage::Block {
                                block,
                                created: true,
                            },
                            (STATE_BLOCK, true) => Stage::Block {
                                block: BATTERY_BLOCK,
                                created: false,
                            },
                            (_, true) => Stage::FirstValues,
                        };
                        Ok(true)
                    }
                    _ => Ok(false),
                }
            }
            Stage::FirstValues | Stage::Done => Ok(false),
        }
    }

    /// A TOC is read: the log's gives the ids, the parameters' the next stage.
    fn toc_read(&mut self, sub: Subsystem) -> Result<(), ConnectError> {
        match sub {
            Subsystem::Log => {
                let id = |name: &'static str| -> Result<u16, ConnectError> {
                    self.log
                        .iter()
                        .find(|i| i.full_name() == name)
                        .map(|i| i.id)
                        .ok_or(ConnectError::NoVariable(name))
                };
                let mut state = [0u16; 6];
                for (s, name) in state.iter_mut().zip(STATE_VARS) {
                    *s = id(name)?;
                }
                let vbat = id(VBAT)?;
                let info = self
                    .log
                    .iter()
                    .find(|i| {
                        i.full_name() == SUPERVISOR_INFO
                            && VarType::from_code(i.type_byte, Subsystem::Log) == Some(VarType::U16)
                    })
                    .map(|i| i.id);
                self.ids = Some(Ids { state, vbat, info });
                self.stage = Stage::Toc {
                    sub: Subsystem::Param,
                    count: None,
                    next: 0,
                };
            }
            Subsystem::Param => {
                let hl = self
                    .params
                    .iter()
                    .find(|i| i.full_name() == "commander.enHighLevel" && i.type_byte & 0x40 == 0);
                self.stage = match hl {
                    Some(i)
                        if VarType::from_code(i.type_byte, Subsystem::Param)
                            == Some(VarType::U8) =>
                    {
                        Stage::HighLevel(i.id)
                    }
                    _ => Stage::Reset,
                };
            }
        }
        Ok(())
    }
}

/// The estimate (vehicle frame: position, velocity) of a state block's values.
pub fn state_values(values: &[u8]) -> Option<([f64; 3], [f64; 3])> {
    let mut x = [0.0; 6];
    for (k, c) in x.iter_mut().enumerate() {
        *c = VarType::F32.decode(values.get(4 * k..)?)?;
    }
    x.iter()
        .all(|c| c.is_finite())
        .then(|| ([x[0], x[1], x[2]], [x[3], x[4], x[5]]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crtp::toc::Item;

    /// A scripted vehicle's answer to one request, as the firmware gives it.
    fn answer(p: &Packet, log: &[(&str, &str)], params: &[(&str, &str, u8)]) -> Vec<Packet> {
        if p.is(crtp::Port::Platform, platform::VERSION) {
            return vec![platform::protocol_answer(12)];
        }
        for (sub, n) in [
            (Subsystem::Log, log.len()),
            (Subsystem::Param, params.len()),
        ] {
            match toc::decode_request(sub, p) {
                Ok(toc::Request::Info) => {
                    let limits = (sub == Subsystem::Log).then_some((16, 128));
                    return vec![toc::info_answer(
                        sub,
                        &toc::Info {
                            count: n as u16,
                            crc: 7,
                            limits,
                        },
                    )];
                }
                Ok(toc::Request::Item(id)) => {
                    let (group, name, type_byte) = match sub {
                        Subsystem::Log => (log[id as usize].0, log[id as usize].1, 7),
                        Subsystem::Param => params[id as usize],
                    };
                    let item = Item {
                        id,
                        type_byte,
                        group: group.into(),
                        name: name.into(),
                    };
                    return vec![toc::item_answer(sub, &item)];
                }
                Err(_) => {}
            }
        }
        if let Ok(param::Request::Write(id, v)) = param::decode_request(p) {
            return vec![param::write_answer(id, &v)];
        }
        if let Ok(c) = clog::decode(p) {
            let mut out = vec![clog::answer(&c, 0)];
            if let Control::Start { block, .. } = c {
                let n = if block == STATE_BLOCK { 6 } else { 1 };
                out.push(clog::data(block, 10, &vec![0u8; 4 * n]));
            }
            return out;
        }
        Vec::new()
    }

    const LOG: &[(&str, &str)] = &[
        ("pm", "vbat"),
        ("stateEstimate", "x"),
        ("stateEstimate", "y"),
        ("stateEstimate", "z"),
        ("stateEstimate", "vx"),
        ("stateEstimate", "vy"),
        ("stateEstimate", "vz"),
    ];

    #[test]
    fn a_vehicle_that_answers_is_connected_with_its_ids_and_both_blocks() {
        let params = [
            ("stabilizer", "stop", 0x28),
            ("commander", "enHighLevel", 0x28),
        ];
        let mut c = Connect::new(1);
        let mut inbox = Vec::new();
        let mut sent = Vec::new();
        for k in 0..200 {
            let out = c.step(k as f64 * 0.001, &inbox).unwrap();
            inbox = out.iter().flat_map(|p| answer(p, LOG, &params)).collect();
            sent.extend(out);
            if c.done() {
                break;
            }
        }
        assert!(c.done(), "{}", c.stage());
        assert_eq!(
            c.ids(),
            Some(Ids {
                state: [1, 2, 3, 4, 5, 6],
                vbat: 0,
                info: None
            })
        );
        assert_eq!(c.toc_sizes(), (7, 2));
        // enHighLevel (id 1) set to 1, then the log reset and the two blocks
        assert!(sent.contains(&param::write_request(1, &[1])));
        let state_start = clog::encode(&Control::Start {
            block: 1,
            period_10ms: 1,
        })
        .unwrap();
        assert!(sent.contains(&state_start));
        assert_eq!(
            sent.last(),
            Some(
                &clog::encode(&Control::Start {
                    block: 2,
                    period_10ms: 50
                })
                .unwrap()
            )
        );
    }

    #[test]
    fn a_lost_answer_is_asked_again_and_old_firmware_is_refused() {
        let mut c = Connect::new(1);
        assert_eq!(
            c.step(0.0, &[]).unwrap(),
            vec![platform::protocol_request()]
        );
        assert!(c.step(0.1, &[]).unwrap().is_empty());
        assert_eq!(
            c.step(0.26, &[]).unwrap(),
            vec![platform::protocol_request()]
        );
        let e = c.step(0.3, &[platform::protocol_answer(11)]).unwrap_err();
        assert_eq!(e, ConnectError::OldFirmware(11));
        assert!(e.to_string().contains("needs 12 or later"));
    }

    #[test]
    fn a_log_without_the_estimate_is_named() {
        let mut c = Connect::new(1);
        let mut inbox = Vec::new();
        let mut err = None;
        for k in 0..50 {
            match c.step(k as f64 * 0.001, &inbox) {
                Ok(out) => inbox = out.iter().flat_map(|p| answer(p, &LOG[..3], &[])).collect(),
                Err(e) => {
                    err = Some(e);
                    break;
                }
            }
        }
        assert_eq!(err, Some(ConnectError::NoVariable("stateEstimate.z")));
    }
}
