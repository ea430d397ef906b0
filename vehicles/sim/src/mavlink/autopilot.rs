//! The autopilot of one simulated MAVLink vehicle: PX4 or ArduPilot Copter as their
//! documentation states them, as far as a swarm flying offboard meets them. Pure: it steps
//! on the time, the messages from the ground and the vehicle's true state, and answers
//! with the messages the vehicle sends and what its position controller is to do
//! ([`Control`]). No sockets, no clock; `vehicle_sim::mavlink::serve` is the shell.
//!
//! Each rule cites where its autopilot documents it: the PX4 User Guide (docs.px4.io,
//! "Offboard Mode", "Hold Mode", "Takeoff Mode", "Land Mode", "Safety"/failsafes and the
//! "Parameter Reference"), the ArduPilot Copter documentation (ardupilot.org/copter,
//! "Guided Mode", "Copter Commands in Guided Mode", "Land Mode", "Arming the motors",
//! "Complete Parameter List") and the MAVLink developer guide (mavlink.io, "Command
//! Protocol", "Message Interval", "Parameter Protocol"). No PX4 or ArduPilot build was run
//! here: the rules are the documented behaviour, not a recording of either.
//!
//! What the sim does not emulate: manual (RC) modes and a pilot, missions, the geofence,
//! the offboard setpoints other than `SET_POSITION_TARGET_LOCAL_NED` in
//! `MAV_FRAME_LOCAL_NED`, data-link-loss failsafes (both autopilots have them disabled by
//! default for a ground station's link), batteries, the estimator's errors (the estimate
//! is the true state once it has started), the autopilots' speed limits and smoothing of a
//! position step (the SE3 controller flies it at its gains), answers to `PING`, and
//! commands outside the `mavlink` crate's common dialect (they do not parse, so they go
//! unanswered; every command it parses gets a `COMMAND_ACK`).

use mavlink::dialects::common::*;
use mavlink::types::CharArray;
use nalgebra::Vector3;
use vehicle::{Setpoint, State};

use vehicle::frame::{self as frames, Geodetic, LocalFrame};

/// The autopilot firmware a simulated vehicle emulates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Firmware {
    /// PX4 (multicopter)
    Px4,
    /// ArduPilot Copter
    ArduCopter,
}

impl Firmware {
    /// The heartbeat's `autopilot` field, by which a ground station (MAVSDK, QGroundControl)
    /// tells the two apart and decodes `custom_mode`.
    pub fn mav_autopilot(self) -> MavAutopilot {
        match self {
            Firmware::Px4 => MavAutopilot::MAV_AUTOPILOT_PX4,
            Firmware::ArduCopter => MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        }
    }

    /// The name a graph file gives it.
    pub fn as_str(self) -> &'static str {
        match self {
            Firmware::Px4 => "px4",
            Firmware::ArduCopter => "ardupilot",
        }
    }
}

/// The modes the sim flies. PX4's `custom_mode` is `main_mode << 16 | sub_mode << 24`
/// (PX4's `px4_custom_mode.h`); ArduCopter's is the mode number (Copter "Flight Modes":
/// the `FLTMODE` values).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// PX4 Hold, `AUTO.LOITER` (main 4, sub 3): hovers where it was when it entered;
    /// the mode PX4 boots into without an RC (PX4 "Hold Mode")
    Px4Hold,
    /// PX4 Takeoff, `AUTO.TAKEOFF` (main 4, sub 2): climbs to `MIS_TAKEOFF_ALT` at
    /// `MPC_TKO_SPEED`, then switches to Hold (PX4 "Takeoff Mode")
    Px4Takeoff,
    /// PX4 Land, `AUTO.LAND` (main 4, sub 6): descends at `MPC_LAND_SPEED` where it is
    /// and disarms `COM_DISARM_LAND` after touching down (PX4 "Land Mode")
    Px4Land,
    /// PX4 Offboard (main 6): flies the setpoints of the ground (PX4 "Offboard Mode")
    Px4Offboard,
    /// ArduCopter STABILIZE (0), the mode it boots into (`INITIAL_MODE` = 0)
    CopterStabilize,
    /// ArduCopter GUIDED (4): flies `SET_POSITION_TARGET_LOCAL_NED` and
    /// `MAV_CMD_NAV_TAKEOFF` (Copter "Guided Mode")
    CopterGuided,
    /// ArduCopter LOITER (5): holds its position
    CopterLoiter,
    /// ArduCopter BRAKE (17): stops as fast as it can and holds there (Copter "Brake
    /// Mode"); MAVSDK's Hold on ArduPilot, and its `Offboard.stop`, switch to it
    CopterBrake,
    /// ArduCopter LAND (9): descends at `LAND_SPEED` and disarms on landing (Copter
    /// "Land Mode")
    CopterLand,
}

/// PX4's main modes (`px4_custom_mode.h`).
const PX4_MAIN_AUTO: u32 = 4;
const PX4_MAIN_OFFBOARD: u32 = 6;
/// PX4's `AUTO` sub-modes.
const PX4_SUB_TAKEOFF: u32 = 2;
const PX4_SUB_LOITER: u32 = 3;
const PX4_SUB_LAND: u32 = 6;

impl Mode {
    /// The heartbeat's `custom_mode`.
    pub fn custom_mode(self) -> u32 {
        let px4 = |main: u32, sub: u32| (main << 16) | (sub << 24);
        match self {
            Mode::Px4Hold => px4(PX4_MAIN_AUTO, PX4_SUB_LOITER),
            Mode::Px4Takeoff => px4(PX4_MAIN_AUTO, PX4_SUB_TAKEOFF),
            Mode::Px4Land => px4(PX4_MAIN_AUTO, PX4_SUB_LAND),
            Mode::Px4Offboard => px4(PX4_MAIN_OFFBOARD, 0),
            Mode::CopterStabilize => 0,
            Mode::CopterGuided => 4,
            Mode::CopterLoiter => 5,
            Mode::CopterLand => 9,
            Mode::CopterBrake => 17,
        }
    }

    /// The mode of a `custom_mode` of `firmware`; `None` for a mode the sim does not fly
    /// (it answers `MAV_RESULT_UNSUPPORTED`).
    pub fn from_custom(firmware: Firmware, custom_mode: u32) -> Option<Mode> {
        match firmware {
            Firmware::Px4 => Self::from_px4((custom_mode >> 16) & 0xff, (custom_mode >> 24) & 0xff),
            Firmware::ArduCopter => match custom_mode {
                0 => Some(Mode::CopterStabilize),
                4 => Some(Mode::CopterGuided),
                5 => Some(Mode::CopterLoiter),
                9 => Some(Mode::CopterLand),
                17 => Some(Mode::CopterBrake),
                _ => None,
            },
        }
    }

    /// PX4's mode of a main and a sub mode (`MAV_CMD_DO_SET_MODE` params 2 and 3).
    fn from_px4(main: u32, sub: u32) -> Option<Mode> {
        match (main, sub) {
            (PX4_MAIN_OFFBOARD, _) => Some(Mode::Px4Offboard),
            (PX4_MAIN_AUTO, PX4_SUB_LOITER) => Some(Mode::Px4Hold),
            (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF) => Some(Mode::Px4Takeoff),
            (PX4_MAIN_AUTO, PX4_SUB_LAND) => Some(Mode::Px4Land),
            _ => None,
        }
    }

    /// The name a ground station shows.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Px4Hold => "Hold (AUTO.LOITER)",
            Mode::Px4Takeoff => "Takeoff (AUTO.TAKEOFF)",
            Mode::Px4Land => "Land (AUTO.LAND)",
            Mode::Px4Offboard => "OFFBOARD",
            Mode::CopterStabilize => "STABILIZE",
            Mode::CopterGuided => "GUIDED",
            Mode::CopterLoiter => "LOITER",
            Mode::CopterLand => "LAND",
            Mode::CopterBrake => "BRAKE",
        }
    }

    fn is_land(self) -> bool {
        matches!(self, Mode::Px4Land | Mode::CopterLand)
    }

    /// Modes that refuse arming: the landing modes (PX4 prevents arming in Land;
    /// ArduCopter's LAND does not allow it) and ArduCopter's BRAKE (nor does it).
    fn refuses_arming(self) -> bool {
        self.is_land() || self == Mode::CopterBrake
    }

    /// The heartbeat's `base_mode` flags of the mode (besides `CUSTOM_MODE_ENABLED` and
    /// `SAFETY_ARMED`): every mode here stabilises; the automatic ones guide (PX4 sets
    /// `AUTO_ENABLED` in its AUTO modes too).
    fn base_flags(self) -> MavModeFlag {
        let stab = MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
        let guided = stab | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
        match self {
            Mode::Px4Hold | Mode::Px4Takeoff | Mode::Px4Land => {
                guided | MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED
            }
            Mode::Px4Offboard | Mode::CopterGuided | Mode::CopterLand | Mode::CopterBrake => guided,
            Mode::CopterStabilize | Mode::CopterLoiter => stab,
        }
    }
}

/// The parameters the emulation obeys, by their autopilots' names and units, at their
/// documented defaults (PX4 "Parameter Reference", Copter "Complete Parameter List")
/// unless the graph file's `takeoff_speed` sets the climb. A ground station reads and sets
/// them with the parameter protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// PX4 `COM_OF_LOSS_T`: offboard setpoints older than this (s) are lost (default 1)
    pub com_of_loss_t: f64,
    /// PX4 `COM_DISARM_LAND`: disarm this long (s) after landing (default 2)
    pub com_disarm_land: f64,
    /// PX4 `COM_DISARM_PRFLT`: disarm this long (s) after arming if it has not taken off
    /// (default 10)
    pub com_disarm_prflt: f64,
    /// PX4 `MIS_TAKEOFF_ALT`: the take-off's height above home (m, default 2.5)
    pub mis_takeoff_alt: f64,
    /// PX4 `MPC_TKO_SPEED`: the take-off's climb rate (m/s, default 1.5)
    pub mpc_tko_speed: f64,
    /// PX4 `MPC_LAND_SPEED`: the landing's descent rate (m/s, default 0.7)
    pub mpc_land_speed: f64,
    /// ArduCopter `WPNAV_SPEED_UP`: the take-off's climb rate (cm/s, default 250)
    pub wpnav_speed_up: f64,
    /// ArduCopter `LAND_SPEED`: the final descent rate (cm/s, default 50)
    pub land_speed: f64,
    /// ArduCopter `GUID_TIMEOUT`: a velocity or acceleration target older than this (s)
    /// stops the vehicle (default 3)
    pub guid_timeout: f64,
    /// ArduCopter `DISARM_DELAY`: an armed copter landed this long (s) disarms (default 10)
    pub disarm_delay: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            com_of_loss_t: 1.0,
            com_disarm_land: 2.0,
            com_disarm_prflt: 10.0,
            mis_takeoff_alt: 2.5,
            mpc_tko_speed: 1.5,
            mpc_land_speed: 0.7,
            wpnav_speed_up: 250.0,
            land_speed: 50.0,
            guid_timeout: 3.0,
            disarm_delay: 10.0,
        }
    }
}

impl Params {
    /// The defaults, the climb rate set to `takeoff_speed` (m/s) when the graph file gives
    /// one, so that the vehicle climbs as the file's take-off does.
    pub fn with_takeoff_speed(takeoff_speed: Option<f64>) -> Self {
        let mut p = Self::default();
        if let Some(v) = takeoff_speed {
            p.mpc_tko_speed = v;
            p.wpnav_speed_up = 100.0 * v;
        }
        p
    }

    /// The names of `firmware`'s parameters, in the order of the parameter list.
    fn names(firmware: Firmware) -> &'static [&'static str] {
        match firmware {
            Firmware::Px4 => &[
                "COM_DISARM_LAND",
                "COM_DISARM_PRFLT",
                "COM_OF_LOSS_T",
                "MIS_TAKEOFF_ALT",
                "MPC_LAND_SPEED",
                "MPC_TKO_SPEED",
            ],
            Firmware::ArduCopter => &[
                "DISARM_DELAY",
                "GUID_TIMEOUT",
                "LAND_SPEED",
                "WPNAV_SPEED_UP",
            ],
        }
    }

    fn slot(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "COM_OF_LOSS_T" => &mut self.com_of_loss_t,
            "COM_DISARM_LAND" => &mut self.com_disarm_land,
            "COM_DISARM_PRFLT" => &mut self.com_disarm_prflt,
            "MIS_TAKEOFF_ALT" => &mut self.mis_takeoff_alt,
            "MPC_TKO_SPEED" => &mut self.mpc_tko_speed,
            "MPC_LAND_SPEED" => &mut self.mpc_land_speed,
            "WPNAV_SPEED_UP" => &mut self.wpnav_speed_up,
            "LAND_SPEED" => &mut self.land_speed,
            "GUID_TIMEOUT" => &mut self.guid_timeout,
            "DISARM_DELAY" => &mut self.disarm_delay,
            _ => return None,
        })
    }
}

/// What the vehicle's position controller is to do this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Control {
    /// disarmed: rotors stopped
    Off,
    /// armed on the ground: rotors at idle, which does not lift it
    Idle,
    /// the SE3 controller tracks this setpoint (world frame, ENU)
    Fly(Setpoint),
}

/// How long the vehicle must rest on the ground before the land detector says landed
/// (s): PX4's `LNDMC_TRIG_TIME` (1 s) and ArduCopter's `LAND_DETECTOR_TRIGGER_SEC` (1 s).
pub const LAND_DETECT_TIME: f64 = 1.0;

/// How long after start the position estimate becomes valid (s): the estimator's start
/// (a real one waits for GPS or motion capture and its own convergence, longer). Before
/// it, no position is reported and arming and the position modes are refused.
pub const ESTIMATOR_START: f64 = 1.0;

/// The age (s) below which the newest offboard setpoint makes a stream: PX4 documents
/// that setpoints must be streaming at more than 2 Hz before OFFBOARD is engaged (PX4
/// "Offboard Mode"), whose period is 0.5 s.
pub const STREAM_MAX_AGE: f64 = 0.5;

/// How close to its take-off height (m) the vehicle must be for the take-off to end.
const TAKEOFF_REACHED: f64 = 0.1;

/// How far below the ground the landing's reference ends (m): it keeps pressing the
/// vehicle down gently until the land detector has it, as a descent at a constant rate does.
const LAND_FLOOR: f64 = -0.2;

/// `MAV_CMD_COMPONENT_ARM_DISARM` param2 that forces arming or disarming past the checks
/// (MAVLink "MAV_CMD_COMPONENT_ARM_DISARM").
const FORCE_MAGIC: f32 = 21196.0;

/// The messages sent periodically, their ids, and their default intervals (s), which
/// `MAV_CMD_SET_MESSAGE_INTERVAL` changes (MAVLink "Message Interval").
const STREAMS: [(u32, f64); 8] = [
    (0, 1.0),   // HEARTBEAT (1 Hz, as both autopilots)
    (1, 1.0),   // SYS_STATUS
    (24, 1.0),  // GPS_RAW_INT
    (31, 0.2),  // ATTITUDE_QUATERNION
    (32, 0.2),  // LOCAL_POSITION_NED
    (33, 0.2),  // GLOBAL_POSITION_INT
    (242, 2.0), // HOME_POSITION
    (245, 0.5), // EXTENDED_SYS_STATE
];

/// `AUTOPILOT_VERSION`'s id, answered on `MAV_CMD_REQUEST_MESSAGE`.
const AUTOPILOT_VERSION_ID: u32 = 148;

/// A periodic message's schedule.
#[derive(Debug, Clone, Copy)]
struct Stream {
    id: u32,
    default: f64,
    /// `None`: switched off
    interval: Option<f64>,
    next: f64,
}

/// An offboard or guided target as the controller flies it.
#[derive(Debug, Clone, Copy)]
struct Target {
    /// world frame, ENU
    sp: Setpoint,
    /// when it came
    at: f64,
    /// ArduCopter: a velocity or acceleration target, which `GUID_TIMEOUT` ends
    times_out: bool,
}

/// A vertical profile: the take-off's climb or the landing's descent at a constant rate.
#[derive(Debug, Clone, Copy)]
struct Ramp {
    /// where it flies over (world x, y) and its heading (ENU yaw)
    x: f64,
    y: f64,
    yaw: f64,
    /// from height `z0` at time `t0` to `z1` at `rate` (m/s)
    z0: f64,
    z1: f64,
    t0: f64,
    rate: f64,
}

impl Ramp {
    fn setpoint(&self, t: f64) -> Setpoint {
        let span = (self.z1 - self.z0).abs();
        let done = self.rate * (t - self.t0).max(0.0);
        let (z, vz) = if done >= span {
            (self.z1, 0.0)
        } else {
            let s = (self.z1 - self.z0).signum();
            (self.z0 + s * done, s * self.rate)
        };
        let mut sp = Setpoint::full(
            Vector3::new(self.x, self.y, z),
            Vector3::new(0.0, 0.0, vz),
            Vector3::zeros(),
        );
        sp.yaw = self.yaw;
        sp
    }

    fn climbing(&self) -> bool {
        self.z1 > self.z0
    }
}

/// A command's parameters, from `COMMAND_LONG` or `COMMAND_INT` (whose `x`, `y`, `z` are
/// params 5-7).
#[derive(Debug, Clone, Copy)]
struct Command {
    command: MavCmd,
    params: [f32; 7],
}

/// One simulated vehicle's autopilot.
#[derive(Debug, Clone)]
pub struct Autopilot {
    firmware: Firmware,
    sysid: u8,
    frame: LocalFrame,
    geo: Geodetic,
    /// the parameters it obeys
    pub params: Params,
    mode: Mode,
    armed: bool,
    armed_at: f64,
    /// left the ground since it was armed
    flown: bool,
    /// the land detector's verdict
    landed: bool,
    ground_since: Option<f64>,
    landed_at: f64,
    mode_since: f64,
    now: f64,
    state: State,
    /// PX4: when the newest valid offboard setpoint came, and that setpoint
    newest: Option<Target>,
    target: Option<Target>,
    /// where a holding mode holds (world), and its heading
    hold: Option<(Vector3<f64>, f64)>,
    ramp: Option<Ramp>,
    /// the heading flown when a setpoint does not give one (ENU yaw)
    yaw_hold: f64,
    /// home, where it was armed (world)
    home: Vector3<f64>,
    streams: Vec<Stream>,
    /// when a ground heartbeat was last seen
    ground_seen: Option<f64>,
    log: Vec<String>,
    /// how many lines of `log` went out as `STATUSTEXT`s
    texts_sent: usize,
    /// what the console hears of but the ground does not (commands not emulated)
    quiet: Vec<String>,
}

impl Autopilot {
    /// The autopilot of a vehicle standing in `state` (at rest on the ground), system id
    /// `sysid`, its local NED frame `frame`, the world's geodetic reference `geo`.
    pub fn new(
        firmware: Firmware,
        sysid: u8,
        frame: LocalFrame,
        geo: Geodetic,
        params: Params,
        state: &State,
    ) -> Self {
        let mode = match firmware {
            Firmware::Px4 => Mode::Px4Hold,
            Firmware::ArduCopter => Mode::CopterStabilize,
        };
        Self {
            firmware,
            sysid,
            frame,
            geo,
            params,
            mode,
            armed: false,
            armed_at: 0.0,
            flown: false,
            landed: true,
            ground_since: Some(0.0),
            landed_at: 0.0,
            mode_since: 0.0,
            now: 0.0,
            state: *state,
            newest: None,
            target: None,
            hold: None,
            ramp: None,
            yaw_hold: frames::yaw_enu(&state.q),
            home: state.p,
            streams: STREAMS
                .iter()
                .map(|&(id, default)| Stream {
                    id,
                    default,
                    interval: Some(default),
                    next: 0.0,
                })
                .collect(),
            ground_seen: None,
            log: Vec::new(),
            texts_sent: 0,
            quiet: Vec::new(),
        }
    }

    /// The firmware it emulates.
    pub fn firmware(&self) -> Firmware {
        self.firmware
    }

    /// Its MAVLink system id.
    pub fn sysid(&self) -> u8 {
        self.sysid
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Whether it is armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// The land detector's verdict.
    pub fn landed(&self) -> bool {
        self.landed
    }

    /// When a ground heartbeat was last seen.
    pub fn ground_seen(&self) -> Option<f64> {
        self.ground_seen
    }

    /// What happened since the last call (mode changes, arming, refusals, failsafes), for
    /// the console.
    pub fn take_log(&mut self) -> Vec<String> {
        let sent = self.texts_sent.min(self.log.len());
        // what has not gone out as a STATUSTEXT yet stays for the next update
        let rest = self.log.split_off(sent);
        let mut taken = std::mem::replace(&mut self.log, rest);
        self.texts_sent = 0;
        taken.append(&mut self.quiet);
        taken
    }

    fn estimate_valid(&self) -> bool {
        self.now >= ESTIMATOR_START
    }

    /// PX4's offboard signal: a valid setpoint younger than [`STREAM_MAX_AGE`].
    fn streaming(&self) -> bool {
        self.newest
            .is_some_and(|n| self.now - n.at <= STREAM_MAX_AGE)
    }

    fn note(&mut self, what: String) {
        self.log.push(what);
    }

    /// A message from the ground, at time `t`; the answers go to `out`. A message
    /// addressed to another system or component is not for it.
    pub fn receive(&mut self, t: f64, msg: &MavMessage, out: &mut Vec<MavMessage>) {
        use mavlink::Message;
        self.now = t;
        if let Some(system) = msg.target_system_id() {
            if !self.for_me(system, msg.target_component_id().unwrap_or(0)) {
                return;
            }
        }
        match msg {
            MavMessage::HEARTBEAT(_) => self.ground_seen = Some(t),
            MavMessage::COMMAND_LONG(c) => {
                let params = [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ];
                self.command(
                    &Command {
                        command: c.command,
                        params,
                    },
                    out,
                );
            }
            MavMessage::COMMAND_INT(c) => {
                let params = [
                    c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
                ];
                self.command(
                    &Command {
                        command: c.command,
                        params,
                    },
                    out,
                );
            }
            // deprecated since 2015, still taken by both autopilots (and sent by pymavlink),
            // as MAV_CMD_DO_SET_MODE, whose ack they send
            #[allow(deprecated)]
            MavMessage::SET_MODE(m) => {
                let result = self.set_mode(m.base_mode.bits().into(), m.custom_mode);
                out.push(ack(MavCmd::MAV_CMD_DO_SET_MODE, result));
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) => match self.firmware {
                Firmware::Px4 => self.px4_setpoint(s),
                Firmware::ArduCopter => self.copter_target(s),
            },
            MavMessage::PARAM_REQUEST_LIST(_) => {
                for i in 0..Params::names(self.firmware).len() {
                    out.push(self.param_value(i));
                }
            }
            MavMessage::PARAM_REQUEST_READ(p) => {
                let names = Params::names(self.firmware);
                let i = if p.param_index >= 0 {
                    Some(p.param_index as usize).filter(|i| *i < names.len())
                } else {
                    let id = param_name(&p.param_id);
                    names.iter().position(|n| *n == id)
                };
                // an unknown parameter gets no answer (MAVLink "Parameter Protocol")
                if let Some(i) = i {
                    out.push(self.param_value(i));
                }
            }
            MavMessage::PARAM_SET(p) => {
                let id = param_name(&p.param_id);
                let names = Params::names(self.firmware);
                if let Some(i) = names.iter().position(|n| *n == id) {
                    if p.param_value.is_finite() {
                        if let Some(slot) = self.params.slot(names[i]) {
                            *slot = f64::from(p.param_value);
                        }
                    }
                    // the answer is the value now in force, set or not
                    out.push(self.param_value(i));
                }
            }
            _ => {}
        }
    }

    /// Commands and messages are for this vehicle when addressed to its system (or to
    /// every system, 0) and to its autopilot component (1) or every component (0).
    fn for_me(&self, system: u8, component: u8) -> bool {
        (system == self.sysid || system == 0) && (component == 0 || component == 1)
    }

    fn param_value(&self, i: usize) -> MavMessage {
        let names = Params::names(self.firmware);
        let mut p = self.params.clone();
        let value = p.slot(names[i]).map(|v| *v).unwrap_or(f64::NAN);
        // every parameter is sent as REAL32, whatever its type on the real autopilot
        // (both encode integers differently; the sim's are all floats)
        MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: value as f32,
            param_count: names.len() as u16,
            param_index: i as u16,
            param_id: CharArray::from(names[i]),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    }

    /// A command; its `COMMAND_ACK` (and what it asked for) go to `out`. Every command gets
    /// exactly one ack (MAVLink "Command Protocol"); one the sim does not do,
    /// `MAV_RESULT_UNSUPPORTED`.
    fn command(&mut self, c: &Command, out: &mut Vec<MavMessage>) {
        let p = &c.params;
        let result = match c.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                let force = p[1] == FORCE_MAGIC;
                if p[0] == 1.0 {
                    self.arm(force)
                } else if p[0] == 0.0 {
                    self.disarm(force)
                } else {
                    MavResult::MAV_RESULT_DENIED
                }
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let custom = match self.firmware {
                    Firmware::Px4 => ((p[1] as u32) << 16) | ((p[2] as u32) << 24),
                    Firmware::ArduCopter => p[1] as u32,
                };
                self.set_mode(p[0] as u32, custom)
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF => self.takeoff(p[6]),
            MavCmd::MAV_CMD_NAV_LAND => self.land(),
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => self.set_interval(p[0], p[1]),
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                let id = p[0] as u32;
                match self.message(id) {
                    Some(m) => {
                        // the ack first, then the message (MAVLink "Message Interval":
                        // MAV_CMD_REQUEST_MESSAGE)
                        out.push(ack(c.command, MavResult::MAV_RESULT_ACCEPTED));
                        out.push(m);
                        return;
                    }
                    None if self.known(id) => MavResult::MAV_RESULT_FAILED,
                    None => MavResult::MAV_RESULT_UNSUPPORTED,
                }
            }
            // superseded by MAV_CMD_REQUEST_MESSAGE, still sent by older ground stations
            #[allow(deprecated)]
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                out.push(ack(c.command, MavResult::MAV_RESULT_ACCEPTED));
                out.push(self.autopilot_version());
                return;
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        if result == MavResult::MAV_RESULT_UNSUPPORTED {
            self.quiet
                .push(format!("{:?} {:?}: unsupported", c.command, c.params));
        }
        out.push(ack(c.command, result));
    }

    /// A refusal: PX4 answers a command it cannot do now with
    /// `MAV_RESULT_TEMPORARILY_REJECTED`, ArduPilot with `MAV_RESULT_FAILED`; both say why
    /// in a `STATUSTEXT` (here: in the log, and in the next outgoing batch).
    fn refuse(&mut self, why: &str) -> MavResult {
        self.note(format!("refused: {why}"));
        match self.firmware {
            Firmware::Px4 => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            Firmware::ArduCopter => MavResult::MAV_RESULT_FAILED,
        }
    }

    /// Arming. Refused without a position estimate (PX4 "Safety": arming needs the
    /// position the mode requires; Copter "Arming the motors": "PreArm: Need Position
    /// Estimate"), while not landed, in a mode that refuses it (PX4's and ArduCopter's
    /// landing modes, ArduCopter's BRAKE), and in PX4's OFFBOARD without a setpoint
    /// stream (PX4 "Offboard Mode": the stream must run "before arming in offboard
    /// mode"). `force` (param2 = 21196) skips the checks. Home is set where it arms
    /// (both autopilots).
    fn arm(&mut self, force: bool) -> MavResult {
        if self.armed {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        if !force {
            if !self.estimate_valid() {
                return self.refuse("arming denied: no position estimate yet");
            }
            if !self.landed {
                return self.refuse("arming denied: not landed");
            }
            if self.mode.refuses_arming() {
                return self.refuse(&format!(
                    "arming denied: not armable in {}",
                    self.mode.name()
                ));
            }
            if self.mode == Mode::Px4Offboard && !self.streaming() {
                return self.refuse("arming denied: no offboard setpoint stream");
            }
        }
        self.armed = true;
        self.armed_at = self.now;
        self.flown = false;
        self.home = self.state.p;
        self.note("armed".into());
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// Disarming: refused in the air unless forced (PX4 "Disarming denied: not landed";
    /// ArduCopter refuses a ground station's disarm in flight without the force value).
    fn disarm(&mut self, force: bool) -> MavResult {
        if !self.armed {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        if !self.landed && !force {
            return self.refuse("disarming denied: not landed");
        }
        self.do_disarm("disarmed");
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn do_disarm(&mut self, why: &str) {
        self.armed = false;
        self.ramp = None;
        self.note(why.into());
    }

    /// `MAV_CMD_DO_SET_MODE` (or `SET_MODE`): `base_mode` must ask for a custom mode (the
    /// only kind either autopilot flies by MAVLink); the rules of each mode are in
    /// [`enter`](Self::enter).
    fn set_mode(&mut self, base_mode: u32, custom: u32) -> MavResult {
        if base_mode & MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as u32 == 0 {
            return MavResult::MAV_RESULT_UNSUPPORTED;
        }
        let Some(mode) = Mode::from_custom(self.firmware, custom) else {
            return MavResult::MAV_RESULT_UNSUPPORTED;
        };
        if self.firmware == Firmware::Px4 && mode == Mode::Px4Takeoff {
            return self.takeoff(f32::NAN);
        }
        self.enter(mode)
    }

    /// Switches to `mode`, or refuses. Every mode here needs the position estimate
    /// (STABILIZE excepted). PX4's OFFBOARD needs a setpoint stream before the switch (PX4
    /// "Offboard Mode": "The vehicle must be already be receiving a stream of MAVLink
    /// setpoint messages ... before ... switching to offboard mode"; its commander checks
    /// the newest setpoint's age; the sim asks for one within [`STREAM_MAX_AGE`], the
    /// period of the documented 2 Hz). A holding mode holds where the vehicle is; a
    /// landing mode descends from there.
    fn enter(&mut self, mode: Mode) -> MavResult {
        if mode == self.mode {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        if mode != Mode::CopterStabilize && !self.estimate_valid() {
            return self.refuse("mode change denied: no position estimate yet");
        }
        if mode == Mode::Px4Offboard && !self.streaming() {
            return self.refuse("switching to OFFBOARD denied: no offboard setpoint stream");
        }
        let from = self.mode;
        self.mode = mode;
        self.mode_since = self.now;
        self.ramp = None;
        self.target = None;
        self.hold = Some((self.state.p, frames::yaw_enu(&self.state.q)));
        self.yaw_hold = frames::yaw_enu(&self.state.q);
        match mode {
            Mode::Px4Offboard => self.target = self.newest,
            Mode::Px4Land | Mode::CopterLand => self.start_descent(),
            _ => {}
        }
        self.note(format!("mode {} -> {}", from.name(), mode.name()));
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn start_descent(&mut self) {
        if self.landed {
            return;
        }
        let rate = match self.firmware {
            Firmware::Px4 => self.params.mpc_land_speed,
            Firmware::ArduCopter => self.params.land_speed / 100.0,
        };
        let p = self.state.p;
        self.ramp = Some(Ramp {
            x: p.x,
            y: p.y,
            yaw: frames::yaw_enu(&self.state.q),
            z0: p.z,
            z1: LAND_FLOOR,
            t0: self.now,
            rate: rate.max(0.05),
        });
    }

    /// `MAV_CMD_NAV_TAKEOFF`, param7 the altitude. PX4 ("Takeoff Mode"): AUTO.TAKEOFF to
    /// param7 metres above mean sea level, or, NaN, to `MIS_TAKEOFF_ALT` above home, at
    /// `MPC_TKO_SPEED`, then Hold; the sim asks for the vehicle armed and landed first
    /// (as MAVSDK's `Action.takeoff` documents: "the vehicle must be armed"). ArduCopter
    /// ("Copter Commands in Guided Mode": MAV_CMD_NAV_TAKEOFF): accepted only armed, in
    /// GUIDED (or another mode with a user take-off, LOITER here), landed, and to an
    /// altitude above the vehicle (param7, metres above home), climbing at
    /// `WPNAV_SPEED_UP`; refused with `MAV_RESULT_FAILED` otherwise.
    fn takeoff(&mut self, alt: f32) -> MavResult {
        if !self.armed {
            return self.refuse("takeoff denied: disarmed");
        }
        if !self.landed {
            return self.refuse("takeoff denied: not landed");
        }
        let (z1, rate) = match self.firmware {
            Firmware::Px4 => {
                let z1 = if alt.is_finite() {
                    f64::from(alt) - self.geo.alt
                } else {
                    self.home.z + self.params.mis_takeoff_alt
                };
                (z1, self.params.mpc_tko_speed)
            }
            Firmware::ArduCopter => {
                if !matches!(self.mode, Mode::CopterGuided | Mode::CopterLoiter) {
                    return self.refuse("takeoff denied: mode has no user takeoff");
                }
                (
                    self.home.z + f64::from(alt),
                    self.params.wpnav_speed_up / 100.0,
                )
            }
        };
        if !z1.is_finite() || z1 <= self.state.p.z {
            return self.refuse("takeoff denied: altitude not above the vehicle");
        }
        if self.firmware == Firmware::Px4 && self.mode != Mode::Px4Takeoff {
            let from = self.mode;
            self.mode = Mode::Px4Takeoff;
            self.mode_since = self.now;
            self.target = None;
            self.note(format!("mode {} -> {}", from.name(), self.mode.name()));
        }
        let p = self.state.p;
        let yaw = frames::yaw_enu(&self.state.q);
        self.ramp = Some(Ramp {
            x: p.x,
            y: p.y,
            yaw,
            z0: p.z,
            z1,
            t0: self.now,
            rate: rate.max(0.05),
        });
        self.hold = Some((Vector3::new(p.x, p.y, z1), yaw));
        self.note(format!("taking off to {:.2} m", z1));
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// `MAV_CMD_NAV_LAND`: PX4 switches to AUTO.LAND, ArduCopter to LAND (both land where
    /// they are).
    fn land(&mut self) -> MavResult {
        let mode = match self.firmware {
            Firmware::Px4 => Mode::Px4Land,
            Firmware::ArduCopter => Mode::CopterLand,
        };
        self.enter(mode)
    }

    /// `MAV_CMD_SET_MESSAGE_INTERVAL`: param1 the message id, param2 the interval in
    /// microseconds, -1 off, 0 the default (MAVLink "Message Interval").
    fn set_interval(&mut self, id: f32, us: f32) -> MavResult {
        let now = self.now;
        let Some(s) = self.streams.iter_mut().find(|s| s.id == id as u32) else {
            return MavResult::MAV_RESULT_UNSUPPORTED;
        };
        s.interval = if us < 0.0 {
            None
        } else if us == 0.0 {
            Some(s.default)
        } else {
            Some((f64::from(us) * 1e-6).max(1e-3))
        };
        s.next = now;
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn known(&self, id: u32) -> bool {
        id == AUTOPILOT_VERSION_ID || self.streams.iter().any(|s| s.id == id)
    }

    /// PX4 takes offboard setpoints per axis: each ignore bit leaves that component out
    /// (PX4 "Offboard Mode": the position, velocity and acceleration of an axis are used
    /// together as setpoint and feed-forwards), force setpoints are refused, and only
    /// `MAV_FRAME_LOCAL_NED` is taken here (PX4 also takes `MAV_FRAME_BODY_NED`, which the
    /// sim ignores). A setpoint with an axis it cannot control (nothing set on it) is
    /// dropped. Outside OFFBOARD a valid setpoint only keeps the stream alive (PX4
    /// publishes it to the controller in OFFBOARD alone).
    fn px4_setpoint(&mut self, s: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
        if s.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED {
            return;
        }
        let m = s.type_mask;
        if m.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_FORCE_SET) {
            return;
        }
        let ign = |b: PositionTargetTypemask| m.contains(b);
        use mavlink::dialects::common::PositionTargetTypemask as T;
        let pos = [
            (!ign(T::POSITION_TARGET_TYPEMASK_X_IGNORE)).then_some(s.x),
            (!ign(T::POSITION_TARGET_TYPEMASK_Y_IGNORE)).then_some(s.y),
            (!ign(T::POSITION_TARGET_TYPEMASK_Z_IGNORE)).then_some(s.z),
        ];
        let vel = [
            (!ign(T::POSITION_TARGET_TYPEMASK_VX_IGNORE)).then_some(s.vx),
            (!ign(T::POSITION_TARGET_TYPEMASK_VY_IGNORE)).then_some(s.vy),
            (!ign(T::POSITION_TARGET_TYPEMASK_VZ_IGNORE)).then_some(s.vz),
        ];
        let acc = [
            (!ign(T::POSITION_TARGET_TYPEMASK_AX_IGNORE)).then_some(s.afx),
            (!ign(T::POSITION_TARGET_TYPEMASK_AY_IGNORE)).then_some(s.afy),
            (!ign(T::POSITION_TARGET_TYPEMASK_AZ_IGNORE)).then_some(s.afz),
        ];
        let controllable = (0..3).all(|k| pos[k].is_some() || vel[k].is_some() || acc[k].is_some());
        if !controllable {
            return;
        }
        let Some(sp) = self.world_setpoint(s, pos, vel, acc) else {
            return;
        };
        let target = Target {
            sp,
            at: self.now,
            times_out: false,
        };
        self.newest = Some(target);
        if self.mode == Mode::Px4Offboard {
            self.target = Some(target);
        }
    }

    /// ArduCopter in GUIDED ("Copter Commands in Guided Mode": SET_POSITION_TARGET_LOCAL_NED):
    /// ignored outside GUIDED; position, velocity and acceleration each all-or-nothing over
    /// the three axes (an ignore bit counts only when all three of its kind are set), flown
    /// as position (+ velocity, + acceleration), velocity (+ acceleration) or acceleration
    /// alone; any other combination, a force, or a frame it does not take stops the
    /// vehicle where it is (it takes the three offset and body NED frames too, which the
    /// sim does not emulate and treats as unsupported). A velocity or acceleration target
    /// stops the vehicle `GUID_TIMEOUT` after it came unless renewed. Landed, GUIDED flies
    /// no target (`MAV_CMD_NAV_TAKEOFF` first); in the air, a target ends a take-off.
    fn copter_target(&mut self, s: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
        if self.mode != Mode::CopterGuided || !self.armed || self.landed {
            return;
        }
        use mavlink::dialects::common::PositionTargetTypemask as T;
        let m = s.type_mask;
        let all = |a: T, b: T, c: T| m.contains(a) && m.contains(b) && m.contains(c);
        let pos_ign = all(
            T::POSITION_TARGET_TYPEMASK_X_IGNORE,
            T::POSITION_TARGET_TYPEMASK_Y_IGNORE,
            T::POSITION_TARGET_TYPEMASK_Z_IGNORE,
        );
        let vel_ign = all(
            T::POSITION_TARGET_TYPEMASK_VX_IGNORE,
            T::POSITION_TARGET_TYPEMASK_VY_IGNORE,
            T::POSITION_TARGET_TYPEMASK_VZ_IGNORE,
        );
        let acc_ign = all(
            T::POSITION_TARGET_TYPEMASK_AX_IGNORE,
            T::POSITION_TARGET_TYPEMASK_AY_IGNORE,
            T::POSITION_TARGET_TYPEMASK_AZ_IGNORE,
        );
        let force = m.contains(T::POSITION_TARGET_TYPEMASK_FORCE_SET);
        let valid_combo = match (pos_ign, vel_ign, acc_ign) {
            // position and velocity (and acceleration), or velocity (and acceleration)
            (_, false, _) => true,
            // acceleration alone, or position alone
            (true, true, false) | (false, true, true) => true,
            // position and acceleration without velocity, or nothing
            _ => false,
        };
        if s.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED
            || (force && !acc_ign)
            || !valid_combo
        {
            self.note("guided target not usable: stopping".into());
            self.stop_here();
            return;
        }
        let three = |ign: bool, v: [f32; 3]| v.map(|x| (!ign).then_some(x));
        let pos = three(pos_ign, [s.x, s.y, s.z]);
        let vel = three(vel_ign, [s.vx, s.vy, s.vz]);
        let acc = three(acc_ign, [s.afx, s.afy, s.afz]);
        let Some(sp) = self.world_setpoint(s, pos, vel, acc) else {
            self.stop_here();
            return;
        };
        self.ramp = None;
        self.target = Some(Target {
            sp,
            at: self.now,
            times_out: pos_ign,
        });
    }

    /// Holds where the vehicle is now, forgetting its target.
    fn stop_here(&mut self) {
        self.target = None;
        self.ramp = None;
        self.hold = Some((self.state.p, frames::yaw_enu(&self.state.q)));
    }

    /// The controller's setpoint (world ENU) of a local NED target: per world axis the
    /// NED axis it comes from (x from E, y from N, z from -D), positions moved by the
    /// frame's origin, a position without a velocity flown at zero velocity (damped), an
    /// acceleration left out as zero feed-forward, an axis with acceleration alone flown
    /// on it alone; the yaw when given, else the one held. `None` when a given number is
    /// not finite.
    fn world_setpoint(
        &mut self,
        s: &SET_POSITION_TARGET_LOCAL_NED_DATA,
        pos: [Option<f32>; 3],
        vel: [Option<f32>; 3],
        acc: [Option<f32>; 3],
    ) -> Option<Setpoint> {
        let given = pos.iter().chain(&vel).chain(&acc).flatten();
        if given.into_iter().any(|x| !x.is_finite()) {
            return None;
        }
        let f = |x: Option<f32>| x.map(f64::from);
        let o = self.frame.origin;
        let mut sp = Setpoint::full(Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        for (r, &(k, sign)) in frames::WORLD_AXIS_FROM_NED.iter().enumerate() {
            sp.p[r] = f(pos[k]).map(|x| o[r] + sign * x);
            // a position without a velocity has no velocity feed-forward but is damped all
            // the same (both autopilots' position loops feed a velocity loop)
            sp.v[r] = f(vel[k]).map(|x| sign * x).or(sp.p[r].map(|_| 0.0));
            sp.a[r] = f(acc[k]).map_or(0.0, |x| sign * x);
        }
        use mavlink::dialects::common::PositionTargetTypemask as T;
        if !s.type_mask.contains(T::POSITION_TARGET_TYPEMASK_YAW_IGNORE) && s.yaw.is_finite() {
            self.yaw_hold = frames::yaw_ned_to_enu(f64::from(s.yaw));
        }
        sp.yaw = self.yaw_hold;
        sp.yaw_rate = if s
            .type_mask
            .contains(T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
            || !s.yaw_rate.is_finite()
        {
            0.0
        } else {
            frames::yaw_rate_ned_to_enu(f64::from(s.yaw_rate))
        };
        Some(sp)
    }

    /// One step at time `t` with the vehicle in `state` (`on_ground`: the model's ground
    /// holds it): the land detector, the failsafes and timers, the periodic telemetry
    /// into `out`, and what the controller is to do until the next step.
    pub fn update(
        &mut self,
        t: f64,
        state: &State,
        on_ground: bool,
        out: &mut Vec<MavMessage>,
    ) -> Control {
        self.now = t;
        self.state = *state;
        self.detect_landing(on_ground);
        self.failsafes();
        let control = self.control();
        self.statustexts(out);
        self.telemetry(out);
        control
    }

    /// The land detector: in the air as soon as the vehicle leaves the ground; landed after
    /// [`LAND_DETECT_TIME`] on it.
    fn detect_landing(&mut self, on_ground: bool) {
        if !on_ground {
            self.ground_since = None;
            if self.landed {
                self.landed = false;
                self.note("in the air".into());
            }
            if self.armed {
                self.flown = true;
            }
            return;
        }
        let since = *self.ground_since.get_or_insert(self.now);
        // a take-off's climb is flown until it lifts the vehicle off
        let climbing = self.ramp.is_some_and(|r| r.climbing());
        if !self.landed && !climbing && self.now - since >= LAND_DETECT_TIME {
            self.landed = true;
            self.landed_at = self.now;
            self.note("landed".into());
            if self.ramp.is_some_and(|r| !r.climbing()) {
                self.ramp = None;
            }
        }
    }

    /// The timers: PX4's offboard loss, ArduCopter's guided timeout, the end of a
    /// take-off, and the disarms after landing.
    fn failsafes(&mut self) {
        let now = self.now;
        // PX4 "Offboard Mode"/"Safety": setpoints lost for COM_OF_LOSS_T -> the offboard
        // loss failsafe. Its default reaction, COM_OBL_RC_ACT = 0, is Position mode, which
        // a vehicle without an RC link cannot fly, so it ends up holding; the sim holds at
        // once, in Hold (AUTO.LOITER), as COM_OBL_RC_ACT = 5 does.
        if self.mode == Mode::Px4Offboard {
            let last = self.newest.map_or(f64::NEG_INFINITY, |n| n.at);
            if now - last > self.params.com_of_loss_t {
                self.note(format!(
                    "failsafe: offboard setpoints lost for {:.2} s (COM_OF_LOSS_T)",
                    self.params.com_of_loss_t
                ));
                self.enter(Mode::Px4Hold);
            }
        }
        // Copter "Guided Mode": GUID_TIMEOUT ends a velocity or acceleration target
        if let Some(t) = self.target {
            if t.times_out && now - t.at > self.params.guid_timeout {
                self.note(format!(
                    "guided target older than {:.1} s (GUID_TIMEOUT): stopping",
                    self.params.guid_timeout
                ));
                self.stop_here();
            }
        }
        // the take-off ends at its height: PX4 switches to Hold, GUIDED/LOITER hold there
        if let Some(r) = self.ramp {
            if r.climbing() && (self.state.p.z - r.z1).abs() <= TAKEOFF_REACHED {
                self.ramp = None;
                self.hold = Some((Vector3::new(r.x, r.y, r.z1), r.yaw));
                self.note("takeoff complete".into());
                if self.mode == Mode::Px4Takeoff {
                    self.mode = Mode::Px4Hold;
                    self.mode_since = now;
                    self.note(format!(
                        "mode {} -> {}",
                        Mode::Px4Takeoff.name(),
                        Mode::Px4Hold.name()
                    ));
                }
            }
        }
        if !self.armed || !self.landed {
            return;
        }
        let since_landed = now - self.landed_at.max(self.armed_at);
        match self.firmware {
            // PX4 "Parameter Reference": COM_DISARM_LAND after landing, COM_DISARM_PRFLT
            // after arming without a take-off; in Land, landed counts from the switch too
            Firmware::Px4 => {
                let landed_for = if self.mode == Mode::Px4Land {
                    now - self.landed_at.max(self.armed_at).max(self.mode_since)
                } else {
                    since_landed
                };
                if (self.flown || self.mode == Mode::Px4Land)
                    && landed_for >= self.params.com_disarm_land
                {
                    self.do_disarm("disarmed after landing (COM_DISARM_LAND)");
                } else if !self.flown
                    && self.mode != Mode::Px4Takeoff
                    && now - self.armed_at >= self.params.com_disarm_prflt
                {
                    self.do_disarm("disarmed: no takeoff (COM_DISARM_PRFLT)");
                }
            }
            // Copter "Land Mode": disarms once landed; otherwise an armed copter landed
            // (throttle low: the sim has no pilot) disarms after DISARM_DELAY
            Firmware::ArduCopter => {
                if self.mode == Mode::CopterLand {
                    self.do_disarm("disarmed: landed (LAND)");
                } else if self.ramp.is_none() && since_landed >= self.params.disarm_delay {
                    self.do_disarm("disarmed: landed for DISARM_DELAY");
                }
            }
        }
    }

    /// What the controller does: nothing disarmed; a take-off's climb whenever it runs;
    /// idle rotors while landed, except in PX4's OFFBOARD, which flies its setpoints from
    /// the ground (PX4 takes off by offboard setpoints); otherwise the target, the landing's
    /// descent, or the hold.
    fn control(&mut self) -> Control {
        if !self.armed {
            return Control::Off;
        }
        if let Some(r) = self.ramp {
            if r.climbing() || !self.landed {
                return Control::Fly(r.setpoint(self.now));
            }
        }
        if self.landed && self.mode != Mode::Px4Offboard {
            return Control::Idle;
        }
        if matches!(self.mode, Mode::Px4Offboard | Mode::CopterGuided) {
            if let Some(t) = self.target {
                return Control::Fly(t.sp);
            }
        }
        let (p, yaw) = *self
            .hold
            .get_or_insert((self.state.p, frames::yaw_enu(&self.state.q)));
        let mut sp = Setpoint::full(p, Vector3::zeros(), Vector3::zeros());
        sp.yaw = yaw;
        Control::Fly(sp)
    }

    /// The log's new refusals and failsafes as `STATUSTEXT`s (both autopilots say why they
    /// refused and what they did).
    fn statustexts(&mut self, out: &mut Vec<MavMessage>) {
        for line in &self.log[self.texts_sent..] {
            let severity = if line.starts_with("refused") || line.starts_with("failsafe") {
                MavSeverity::MAV_SEVERITY_WARNING
            } else {
                MavSeverity::MAV_SEVERITY_INFO
            };
            let text: String = line.chars().take(50).collect();
            out.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity,
                text: CharArray::from(text.as_str()),
            }));
        }
        self.texts_sent = self.log.len();
    }

    fn telemetry(&mut self, out: &mut Vec<MavMessage>) {
        let now = self.now;
        for i in 0..self.streams.len() {
            let s = self.streams[i];
            let Some(interval) = s.interval else {
                continue;
            };
            if now + 1e-9 < s.next {
                continue;
            }
            // a late step sends once and keeps the schedule's phase
            let mut next = s.next + interval;
            if next <= now {
                next = now + interval;
            }
            self.streams[i].next = next;
            if let Some(m) = self.message(s.id) {
                out.push(m);
            }
        }
    }

    /// Message `id` as the vehicle would send it now; `None` for one it does not send, or
    /// not yet (the position ones before the estimate is valid, as both autopilots).
    pub fn message(&self, id: u32) -> Option<MavMessage> {
        let ms = (self.now * 1000.0) as u32;
        let s = &self.state;
        let ned = self.frame.to_ned(&s.p);
        let vned = frames::vector_world_to_ned(&s.v);
        let valid = self.estimate_valid();
        Some(match id {
            0 => self.heartbeat(),
            1 => self.sys_status(),
            24 => {
                let (lat, lon, alt) = self.geo.of(&s.p);
                MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                    time_usec: (self.now * 1e6) as u64,
                    lat: (lat * 1e7) as i32,
                    lon: (lon * 1e7) as i32,
                    alt: (alt * 1000.0) as i32,
                    eph: 70,
                    epv: 100,
                    vel: (s.v.xy().norm() * 100.0) as u16,
                    cog: u16::MAX,
                    fix_type: if valid {
                        GpsFixType::GPS_FIX_TYPE_3D_FIX
                    } else {
                        GpsFixType::GPS_FIX_TYPE_NO_FIX
                    },
                    satellites_visible: if valid { 12 } else { 0 },
                })
            }
            31 => {
                let q = frames::attitude_world_to_ned(&s.q);
                let w = frames::rates_flu_to_frd(&s.w);
                MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                    time_boot_ms: ms,
                    q1: q[0] as f32,
                    q2: q[1] as f32,
                    q3: q[2] as f32,
                    q4: q[3] as f32,
                    rollspeed: w.x as f32,
                    pitchspeed: w.y as f32,
                    yawspeed: w.z as f32,
                })
            }
            32 if valid => MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: ms,
                x: ned.x as f32,
                y: ned.y as f32,
                z: ned.z as f32,
                vx: vned.x as f32,
                vy: vned.y as f32,
                vz: vned.z as f32,
            }),
            33 if valid => {
                let (lat, lon, alt) = self.geo.of(&s.p);
                let yaw = frames::yaw_enu_to_ned(frames::yaw_enu(&s.q)).to_degrees();
                MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: ms,
                    lat: (lat * 1e7).round() as i32,
                    lon: (lon * 1e7).round() as i32,
                    alt: (alt * 1000.0).round() as i32,
                    relative_alt: ((s.p.z - self.home.z) * 1000.0).round() as i32,
                    vx: (vned.x * 100.0).round() as i16,
                    vy: (vned.y * 100.0).round() as i16,
                    vz: (vned.z * 100.0).round() as i16,
                    hdg: ((yaw.rem_euclid(360.0) * 100.0).round() as u16) % 36000,
                })
            }
            242 if valid => {
                let (lat, lon, alt) = self.geo.of(&self.home);
                let h = self.frame.to_ned(&self.home);
                MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                    latitude: (lat * 1e7).round() as i32,
                    longitude: (lon * 1e7).round() as i32,
                    altitude: (alt * 1000.0).round() as i32,
                    x: h.x as f32,
                    y: h.y as f32,
                    z: h.z as f32,
                    q: [1.0, 0.0, 0.0, 0.0],
                    approach_x: 0.0,
                    approach_y: 0.0,
                    approach_z: 0.0,
                })
            }
            245 => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: self.landed_state(),
            }),
            AUTOPILOT_VERSION_ID => self.autopilot_version(),
            _ => return None,
        })
    }

    /// The landed state of `EXTENDED_SYS_STATE`.
    pub fn landed_state(&self) -> MavLandedState {
        if self.landed {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        } else if self.ramp.is_some_and(|r| r.climbing()) {
            MavLandedState::MAV_LANDED_STATE_TAKEOFF
        } else if self.mode.is_land() {
            MavLandedState::MAV_LANDED_STATE_LANDING
        } else {
            MavLandedState::MAV_LANDED_STATE_IN_AIR
        }
    }

    /// The heartbeat: a quadrotor, its autopilot, `CUSTOM_MODE_ENABLED` (and
    /// `SAFETY_ARMED` when armed) with the mode's flags, the mode in the autopilot's
    /// encoding, standby or active.
    pub fn heartbeat(&self) -> MavMessage {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | self.mode.base_flags();
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: self.firmware.mav_autopilot(),
            base_mode: base,
            system_status: if self.armed {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    fn sys_status(&self) -> MavMessage {
        use mavlink::dialects::common::MavSysStatusSensor as S;
        let sensors = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | S::MAV_SYS_STATUS_SENSOR_3D_MAG
            | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | S::MAV_SYS_STATUS_SENSOR_GPS
            | S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | S::MAV_SYS_STATUS_AHRS
            | S::MAV_SYS_STATUS_SENSOR_BATTERY
            | S::MAV_SYS_STATUS_PREARM_CHECK;
        let mut health = sensors;
        if !self.estimate_valid() {
            health.remove(S::MAV_SYS_STATUS_SENSOR_GPS | S::MAV_SYS_STATUS_AHRS);
        }
        // the pre-arm bit: healthy when it would arm (MAVLink: "always healthy when armed")
        let armable =
            self.armed || (self.estimate_valid() && self.landed && !self.mode.refuses_arming());
        if !armable {
            health.remove(S::MAV_SYS_STATUS_PREARM_CHECK);
        }
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: sensors,
            onboard_control_sensors_enabled: sensors,
            onboard_control_sensors_health: health,
            load: 100,
            voltage_battery: 16_200,
            current_battery: -1,
            drop_rate_comm: 0,
            errors_comm: 0,
            errors_count1: 0,
            errors_count2: 0,
            errors_count3: 0,
            errors_count4: 0,
            battery_remaining: 100,
        })
    }

    /// `AUTOPILOT_VERSION`: MAVLink 2, the offboard local setpoint, `COMMAND_INT`, the
    /// autopilot's parameter encoding; the release whose documented behaviour is
    /// emulated (PX4 1.15, ArduCopter 4.5, as "dev" builds: it is a simulation), and
    /// "plantsim" as the custom version so that a log tells it from the real one.
    fn autopilot_version(&self) -> MavMessage {
        use mavlink::dialects::common::MavProtocolCapability as C;
        let mut caps = C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT;
        let version = match self.firmware {
            Firmware::Px4 => {
                caps |= C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE;
                (1 << 24) | (15 << 16)
            }
            Firmware::ArduCopter => {
                caps |= C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST;
                (4 << 24) | (5 << 16)
            }
        };
        MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: caps,
            uid: u64::from(self.sysid),
            flight_sw_version: version,
            middleware_sw_version: 0,
            os_sw_version: 0,
            board_version: 0,
            vendor_id: 0,
            product_id: 0,
            flight_custom_version: *b"plantsim",
            middleware_custom_version: [0; 8],
            os_custom_version: [0; 8],
        })
    }
}

/// A `COMMAND_ACK`.
fn ack(command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result })
}

/// A parameter's name from its 16-character field (NUL-padded, or not when 16 long).
fn param_name(id: &CharArray<16>) -> String {
    let bytes: &[u8; 16] = id;
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    use mavlink::dialects::common::PositionTargetTypemask as T;

    const SYS: u8 = 2;

    fn ground() -> State {
        let mut s = State::level(Vector3::new(1.0, 2.0, 0.0), 0.0);
        s.q = frames::level(FRAC_PI_2);
        s
    }

    fn flying(z: f64) -> State {
        let mut s = ground();
        s.p.z = z;
        s
    }

    fn autopilot(firmware: Firmware) -> Autopilot {
        Autopilot::new(
            firmware,
            SYS,
            LocalFrame {
                origin: Vector3::new(1.0, 0.0, 0.0),
            },
            Geodetic::default(),
            Params::default(),
            &ground(),
        )
    }

    /// Past the estimator's start, standing on the ground.
    fn ready(firmware: Firmware) -> Autopilot {
        let mut a = autopilot(firmware);
        let mut out = Vec::new();
        a.update(ESTIMATOR_START, &ground(), true, &mut out);
        a
    }

    fn long(command: MavCmd, p: [f32; 7]) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: SYS,
            target_component: 1,
            confirmation: 0,
        })
    }

    /// The results of the acks in `out` for `command`.
    fn acks(out: &[MavMessage], command: MavCmd) -> Vec<MavResult> {
        out.iter()
            .filter_map(|m| match m {
                MavMessage::COMMAND_ACK(a) if a.command == command => Some(a.result),
                _ => None,
            })
            .collect()
    }

    /// Sends `msg` at `t` and returns the one ack's result for `command`.
    fn ask(a: &mut Autopilot, t: f64, command: MavCmd, p: [f32; 7]) -> MavResult {
        let mut out = Vec::new();
        a.receive(t, &long(command, p), &mut out);
        let r = acks(&out, command);
        assert_eq!(r.len(), 1, "one ack per command: {out:?}");
        r[0]
    }

    fn arm(a: &mut Autopilot, t: f64) -> MavResult {
        ask(
            a,
            t,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }

    fn set_mode(a: &mut Autopilot, t: f64, mode: Mode) -> MavResult {
        let c = mode.custom_mode();
        let (p2, p3) = match a.firmware() {
            Firmware::Px4 => (((c >> 16) & 0xff) as f32, (c >> 24) as f32),
            Firmware::ArduCopter => (c as f32, 0.0),
        };
        ask(
            a,
            t,
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, p2, p3, 0.0, 0.0, 0.0, 0.0],
        )
    }

    fn target(mask: T, frame: MavFrame, ned: [f32; 3], vel: [f32; 3], acc: [f32; 3]) -> MavMessage {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: 0,
            x: ned[0],
            y: ned[1],
            z: ned[2],
            vx: vel[0],
            vy: vel[1],
            vz: vel[2],
            afx: acc[0],
            afy: acc[1],
            afz: acc[2],
            yaw: 0.0,
            yaw_rate: 0.0,
            type_mask: mask,
            target_system: SYS,
            target_component: 1,
            coordinate_frame: frame,
        })
    }

    /// Position only (velocity, acceleration and yaw rate ignored), local NED.
    fn position(ned: [f32; 3]) -> MavMessage {
        let mask = T::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
        target(mask, MavFrame::MAV_FRAME_LOCAL_NED, ned, [0.0; 3], [0.0; 3])
    }

    fn send(a: &mut Autopilot, t: f64, msg: &MavMessage) -> Vec<MavMessage> {
        let mut out = Vec::new();
        a.receive(t, msg, &mut out);
        out
    }

    fn step(a: &mut Autopilot, t: f64, s: &State, on_ground: bool) -> Control {
        let mut out = Vec::new();
        a.update(t, s, on_ground, &mut out)
    }

    fn heartbeat(a: &Autopilot) -> HEARTBEAT_DATA {
        match a.heartbeat() {
            MavMessage::HEARTBEAT(h) => h,
            _ => unreachable!(),
        }
    }

    fn fly(c: Control) -> Setpoint {
        match c {
            Control::Fly(sp) => sp,
            other => panic!("not flying: {other:?}"),
        }
    }

    #[test]
    fn the_heartbeat_names_the_autopilot_and_encodes_its_boot_mode() {
        let a = autopilot(Firmware::Px4);
        let h = heartbeat(&a);
        assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
        assert_eq!(h.mavtype, MavType::MAV_TYPE_QUADROTOR);
        // Hold: AUTO (main 4) LOITER (sub 3)
        assert_eq!(h.custom_mode, (4 << 16) | (3 << 24));
        assert!(h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
        assert!(!h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert_eq!(h.system_status, MavState::MAV_STATE_STANDBY);
        let h = heartbeat(&autopilot(Firmware::ArduCopter));
        assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
        assert_eq!(h.custom_mode, 0, "STABILIZE");
        assert_eq!(Mode::Px4Offboard.custom_mode(), 6 << 16);
        assert_eq!(Mode::Px4Land.custom_mode(), (4 << 16) | (6 << 24));
        assert_eq!(Mode::Px4Takeoff.custom_mode(), (4 << 16) | (2 << 24));
        for (m, c) in [
            (Mode::CopterGuided, 4),
            (Mode::CopterLoiter, 5),
            (Mode::CopterLand, 9),
        ] {
            assert_eq!(m.custom_mode(), c);
            assert_eq!(Mode::from_custom(Firmware::ArduCopter, c), Some(m));
        }
        assert_eq!(
            Mode::from_custom(Firmware::Px4, 3 << 16),
            None,
            "POSCTL is not flown"
        );
    }

    #[test]
    fn no_position_and_no_arming_before_the_estimate_then_both() {
        let mut a = autopilot(Firmware::Px4);
        let mut out = Vec::new();
        a.update(0.0, &ground(), true, &mut out);
        assert!(a.message(32).is_none() && a.message(33).is_none());
        assert!(out.iter().any(|m| matches!(m, MavMessage::HEARTBEAT(_))));
        assert_eq!(arm(&mut a, 0.5), MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
        a.update(ESTIMATOR_START, &ground(), true, &mut out);
        match a.message(32) {
            // world (1, 2, 0) with the origin at (1, 0, 0): N = 2, E = 0, D = 0
            Some(MavMessage::LOCAL_POSITION_NED(p)) => {
                assert_eq!((p.x, p.y, p.z), (2.0, 0.0, 0.0));
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(arm(&mut a, ESTIMATOR_START), MavResult::MAV_RESULT_ACCEPTED);
        let h = heartbeat(&a);
        assert!(h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert_eq!(h.system_status, MavState::MAV_STATE_ACTIVE);
        // ArduPilot refuses with FAILED
        let mut c = autopilot(Firmware::ArduCopter);
        assert_eq!(arm(&mut c, 0.1), MavResult::MAV_RESULT_FAILED);
    }

    #[test]
    fn px4_refuses_offboard_without_a_setpoint_stream() {
        let mut a = ready(Firmware::Px4);
        let t = ESTIMATOR_START;
        assert_eq!(
            set_mode(&mut a, t, Mode::Px4Offboard),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        assert_eq!(a.mode(), Mode::Px4Hold);
        // a stream that stopped more than half a second ago is no stream
        send(&mut a, t, &position([2.0, 0.0, -1.0]));
        assert_eq!(
            set_mode(&mut a, t + 0.6, Mode::Px4Offboard),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        // nor is one in a frame it does not take, or a force setpoint
        let body = target(
            T::empty(),
            MavFrame::MAV_FRAME_BODY_FRD,
            [0.0; 3],
            [0.0; 3],
            [0.0; 3],
        );
        send(&mut a, t + 0.7, &body);
        let force = target(
            T::POSITION_TARGET_TYPEMASK_FORCE_SET,
            MavFrame::MAV_FRAME_LOCAL_NED,
            [0.0; 3],
            [0.0; 3],
            [0.0; 3],
        );
        send(&mut a, t + 0.7, &force);
        assert_eq!(
            set_mode(&mut a, t + 0.8, Mode::Px4Offboard),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        send(&mut a, t + 0.9, &position([2.0, 0.0, -1.0]));
        assert_eq!(
            set_mode(&mut a, t + 1.0, Mode::Px4Offboard),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(a.mode(), Mode::Px4Offboard);
        assert_eq!(heartbeat(&a).custom_mode, 6 << 16);
    }

    #[test]
    fn px4_falls_to_hold_when_offboard_setpoints_stop_for_com_of_loss_t() {
        let mut a = ready(Firmware::Px4);
        let mut t = ESTIMATOR_START;
        send(&mut a, t, &position([2.0, 0.0, -1.0]));
        assert_eq!(arm(&mut a, t), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(
            set_mode(&mut a, t, Mode::Px4Offboard),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let air = flying(1.0);
        // streaming at 10 Hz for 2 s: offboard flies the setpoint
        for _ in 0..20 {
            t += 0.1;
            send(&mut a, t, &position([2.0, 0.0, -1.0]));
            let sp = fly(step(&mut a, t, &air, false));
            assert_eq!(sp.p, [Some(1.0), Some(2.0), Some(1.0)]);
            // a position alone is flown damped, at zero velocity
            assert_eq!(sp.v, [Some(0.0); 3]);
        }
        // silent: still offboard at 0.95 s, Hold past COM_OF_LOSS_T = 1 s
        step(&mut a, t + 0.95, &air, false);
        assert_eq!(a.mode(), Mode::Px4Offboard);
        let mut moved = air;
        moved.p.x = 1.3;
        let sp = fly(step(&mut a, t + 1.01, &moved, false));
        assert_eq!(a.mode(), Mode::Px4Hold);
        // it holds where it was when the failsafe struck, not the lost setpoint
        assert_eq!(sp.p, [Some(1.3), Some(2.0), Some(1.0)]);
        assert_eq!(sp.v, [Some(0.0); 3]);
        assert!(a.take_log().iter().any(|l| l.contains("COM_OF_LOSS_T")));
        // and a parameter set by the ground changes the timeout
        let mut b = ready(Firmware::Px4);
        let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: 3.0,
            target_system: SYS,
            target_component: 1,
            param_id: CharArray::from("COM_OF_LOSS_T"),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        let answer = send(&mut b, 1.0, &set);
        assert!(matches!(&answer[..], [MavMessage::PARAM_VALUE(v)] if v.param_value == 3.0));
        send(&mut b, 1.0, &position([2.0, 0.0, -1.0]));
        arm(&mut b, 1.0);
        set_mode(&mut b, 1.0, Mode::Px4Offboard);
        step(&mut b, 3.5, &air, false);
        assert_eq!(b.mode(), Mode::Px4Offboard);
        step(&mut b, 4.1, &air, false);
        assert_eq!(b.mode(), Mode::Px4Hold);
    }

    #[test]
    fn px4_takes_each_axis_of_a_setpoint_on_its_own_in_the_world_frame() {
        let mut a = ready(Firmware::Px4);
        let t = ESTIMATOR_START;
        // the measured feedback mode: x, y acceleration alone, z position and velocity
        let mask = T::POSITION_TARGET_TYPEMASK_X_IGNORE
            | T::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
        let m = target(
            mask,
            MavFrame::MAV_FRAME_LOCAL_NED,
            [9.0, 9.0, -1.5],
            [9.0, 9.0, -0.25],
            [0.5, -0.25, 9.0],
        );
        send(&mut a, t, &m);
        arm(&mut a, t);
        set_mode(&mut a, t, Mode::Px4Offboard);
        let sp = fly(step(&mut a, t, &ground(), true));
        // world x from E, y from N, z from -D (+ the origin's x = 1 on positions)
        assert_eq!(sp.p, [None, None, Some(1.5)]);
        assert_eq!(sp.v, [None, None, Some(0.25)]);
        assert_eq!(sp.a, Vector3::new(-0.25, 0.5, 0.0));
        // yaw 0 (north) is ENU yaw pi/2
        assert!((sp.yaw - FRAC_PI_2).abs() < 1e-12);
        // an axis with nothing on it cannot be flown: the setpoint is dropped
        let none_on_z =
            mask | T::POSITION_TARGET_TYPEMASK_Z_IGNORE | T::POSITION_TARGET_TYPEMASK_VZ_IGNORE;
        let bad = target(
            none_on_z,
            MavFrame::MAV_FRAME_LOCAL_NED,
            [0.0; 3],
            [0.0; 3],
            [0.0; 3],
        );
        send(&mut a, t + 0.1, &bad);
        assert_eq!(fly(step(&mut a, t + 0.1, &ground(), true)), sp);
    }

    #[test]
    fn ardupilot_ignores_targets_outside_guided_and_on_the_ground() {
        let mut a = ready(Firmware::ArduCopter);
        let t = ESTIMATOR_START;
        assert_eq!(arm(&mut a, t), MavResult::MAV_RESULT_ACCEPTED);
        // LOITER in the air holds, whatever targets come
        let air = flying(1.0);
        step(&mut a, t, &air, false);
        assert_eq!(
            set_mode(&mut a, t, Mode::CopterLoiter),
            MavResult::MAV_RESULT_ACCEPTED
        );
        send(&mut a, t, &position([5.0, 5.0, -2.0]));
        assert_eq!(
            fly(step(&mut a, t + 0.01, &air, false)).p,
            [Some(1.0), Some(2.0), Some(1.0)]
        );
        // GUIDED flies them
        assert_eq!(
            set_mode(&mut a, t + 0.02, Mode::CopterGuided),
            MavResult::MAV_RESULT_ACCEPTED
        );
        send(&mut a, t + 0.03, &position([5.0, 5.0, -2.0]));
        assert_eq!(
            fly(step(&mut a, t + 0.04, &air, false)).p,
            [Some(6.0), Some(5.0), Some(2.0)]
        );
        // landed, GUIDED flies nothing: idle rotors, targets dropped
        let mut b = ready(Firmware::ArduCopter);
        set_mode(&mut b, t, Mode::CopterGuided);
        arm(&mut b, t);
        send(&mut b, t, &position([5.0, 5.0, -2.0]));
        assert_eq!(step(&mut b, t + 0.01, &ground(), true), Control::Idle);
    }

    #[test]
    fn ardupilot_takes_off_only_armed_in_guided_and_on_the_ground() {
        let mut a = ready(Firmware::ArduCopter);
        let t = ESTIMATOR_START;
        let takeoff = |a: &mut Autopilot, t: f64, alt: f32| {
            ask(
                a,
                t,
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, alt],
            )
        };
        set_mode(&mut a, t, Mode::CopterGuided);
        assert_eq!(
            takeoff(&mut a, t, 1.0),
            MavResult::MAV_RESULT_FAILED,
            "disarmed"
        );
        let mut s = ready(Firmware::ArduCopter);
        arm(&mut s, t);
        assert_eq!(
            takeoff(&mut s, t, 1.0),
            MavResult::MAV_RESULT_FAILED,
            "STABILIZE"
        );
        arm(&mut a, t);
        assert_eq!(
            takeoff(&mut a, t, 0.0),
            MavResult::MAV_RESULT_FAILED,
            "not upwards"
        );
        assert_eq!(takeoff(&mut a, t, 1.0), MavResult::MAV_RESULT_ACCEPTED);
        // climbing at WPNAV_SPEED_UP (250 cm/s): 0.5 m after 0.2 s
        let sp = fly(step(&mut a, t + 0.2, &ground(), true));
        assert!(
            (sp.p[2].unwrap() - 0.5).abs() < 1e-9 && sp.v[2] == Some(2.5),
            "{sp:?}"
        );
        let mut out = Vec::new();
        a.update(t + 0.3, &flying(0.3), false, &mut out);
        assert_eq!(
            a.message(245).map(|m| match m {
                MavMessage::EXTENDED_SYS_STATE(e) => e.landed_state,
                _ => unreachable!(),
            }),
            Some(MavLandedState::MAV_LANDED_STATE_TAKEOFF)
        );
        assert_eq!(
            takeoff(&mut a, t + 0.3, 1.0),
            MavResult::MAV_RESULT_FAILED,
            "in the air"
        );
        // at the height it holds there, in GUIDED
        let sp = fly(step(&mut a, t + 1.0, &flying(0.95), false));
        assert_eq!(sp.p, [Some(1.0), Some(2.0), Some(1.0)]);
        assert_eq!(sp.v[2], Some(0.0));
        assert_eq!(a.mode(), Mode::CopterGuided);
    }

    #[test]
    fn ardupilot_stops_a_velocity_target_after_guid_timeout_but_keeps_a_position() {
        let mut a = ready(Firmware::ArduCopter);
        let t = ESTIMATOR_START;
        set_mode(&mut a, t, Mode::CopterGuided);
        arm(&mut a, t);
        let air = flying(1.0);
        step(&mut a, t, &air, false);
        let vel = T::POSITION_TARGET_TYPEMASK_X_IGNORE
            | T::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | T::POSITION_TARGET_TYPEMASK_Z_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE;
        send(
            &mut a,
            t,
            &target(
                vel,
                MavFrame::MAV_FRAME_LOCAL_NED,
                [0.0; 3],
                [1.0, 0.0, 0.0],
                [0.0; 3],
            ),
        );
        let sp = fly(step(&mut a, t + 2.9, &air, false));
        assert_eq!((sp.p, sp.v), ([None; 3], [Some(0.0), Some(1.0), Some(0.0)]));
        let mut there = air;
        there.p.y = 4.9;
        let sp = fly(step(&mut a, t + 3.01, &there, false));
        assert_eq!(
            sp.p,
            [Some(1.0), Some(4.9), Some(1.0)],
            "stopped where it was"
        );
        // a position target does not time out
        send(&mut a, t + 4.0, &position([3.0, 0.0, -1.0]));
        let sp = fly(step(&mut a, t + 30.0, &there, false));
        assert_eq!(sp.p, [Some(1.0), Some(3.0), Some(1.0)]);
    }

    #[test]
    fn ardupilot_reads_ignore_bits_all_or_nothing_and_stops_on_what_it_cannot_fly() {
        let mut a = ready(Firmware::ArduCopter);
        let t = ESTIMATOR_START;
        set_mode(&mut a, t, Mode::CopterGuided);
        arm(&mut a, t);
        let air = flying(1.0);
        step(&mut a, t, &air, false);
        // x and y position ignored but not z: not "position ignored", so all three are used
        let partial = T::POSITION_TARGET_TYPEMASK_X_IGNORE
            | T::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE;
        send(
            &mut a,
            t,
            &target(
                partial,
                MavFrame::MAV_FRAME_LOCAL_NED,
                [0.0, 0.0, -1.5],
                [0.0; 3],
                [0.0; 3],
            ),
        );
        let sp = fly(step(&mut a, t + 0.01, &air, false));
        assert_eq!(sp.p, [Some(1.0), Some(0.0), Some(1.5)]);
        // position and acceleration without velocity is no combination it flies: stop
        let pos_acc = T::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VZ_IGNORE;
        let mut there = air;
        there.p.x = 1.2;
        step(&mut a, t + 0.02, &there, false);
        send(
            &mut a,
            t + 0.02,
            &target(
                pos_acc,
                MavFrame::MAV_FRAME_LOCAL_NED,
                [0.0; 3],
                [0.0; 3],
                [1.0; 3],
            ),
        );
        assert_eq!(
            fly(step(&mut a, t + 0.03, &there, false)).p,
            [Some(1.2), Some(2.0), Some(1.0)]
        );
        // so does a frame it is not given here
        send(&mut a, t + 0.04, &position([5.0, 5.0, -2.0]));
        let global = target(
            T::empty(),
            MavFrame::MAV_FRAME_GLOBAL,
            [0.0; 3],
            [0.0; 3],
            [0.0; 3],
        );
        send(&mut a, t + 0.05, &global);
        assert_eq!(
            fly(step(&mut a, t + 0.06, &there, false)).p,
            [Some(1.2), Some(2.0), Some(1.0)]
        );
    }

    #[test]
    fn every_command_gets_one_ack_and_what_is_not_done_is_unsupported() {
        let mut a = ready(Firmware::Px4);
        let t = ESTIMATOR_START;
        assert_eq!(
            ask(&mut a, t, MavCmd::MAV_CMD_DO_SET_HOME, [0.0; 7]),
            MavResult::MAV_RESULT_UNSUPPORTED
        );
        // POSCTL: a mode the sim does not fly
        assert_eq!(
            ask(
                &mut a,
                t,
                MavCmd::MAV_CMD_DO_SET_MODE,
                [1.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            ),
            MavResult::MAV_RESULT_UNSUPPORTED
        );
        // REQUEST_MESSAGE: the ack, then the message
        let mut out = Vec::new();
        a.receive(
            t,
            &long(
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            &mut out,
        );
        assert!(
            matches!(&out[..], [MavMessage::COMMAND_ACK(k), MavMessage::AUTOPILOT_VERSION(v)]
            if k.result == MavResult::MAV_RESULT_ACCEPTED && v.flight_custom_version == *b"plantsim")
        );
        assert_eq!(
            ask(
                &mut a,
                t,
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                [397.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            ),
            MavResult::MAV_RESULT_UNSUPPORTED
        );
        // another system's command is not answered
        let mut other = long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        if let MavMessage::COMMAND_LONG(c) = &mut other {
            c.target_system = SYS + 1;
        }
        assert!(send(&mut a, t, &other).is_empty());
        assert!(!a.armed());
    }

    #[test]
    fn set_message_interval_sets_the_rate_and_switches_a_message_off() {
        let mut a = autopilot(Firmware::Px4);
        let count = |a: &mut Autopilot, from: f64, id: u32| {
            let mut n = 0;
            for k in 0..1000 {
                let mut out = Vec::new();
                a.update(from + k as f64 * 0.001, &ground(), true, &mut out);
                n += out.iter().filter(|m| m.message_id() == id).count();
            }
            n
        };
        use mavlink::Message;
        assert_eq!(count(&mut a, 1.0, 32), 5, "the default 5 Hz");
        let r = ask(
            &mut a,
            2.0,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [32.0, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(count(&mut a, 2.0, 32), 50);
        ask(
            &mut a,
            3.0,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [32.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(count(&mut a, 3.0, 32), 0);
        assert_eq!(
            ask(
                &mut a,
                4.0,
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [9999.0, 1000.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            ),
            MavResult::MAV_RESULT_UNSUPPORTED
        );
        assert_eq!(count(&mut a, 4.0, 0), 1, "heartbeat at 1 Hz");
    }

    #[test]
    fn disarming_in_the_air_is_refused_unless_forced_and_arming_in_land_is_refused() {
        for fw in [Firmware::Px4, Firmware::ArduCopter] {
            let mut a = ready(fw);
            let t = ESTIMATOR_START;
            arm(&mut a, t);
            step(&mut a, t + 0.1, &flying(1.0), false);
            let disarm = |a: &mut Autopilot, force: f32| {
                ask(
                    a,
                    t + 0.2,
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    [0.0, force, 0.0, 0.0, 0.0, 0.0, 0.0],
                )
            };
            assert_ne!(
                disarm(&mut a, 0.0),
                MavResult::MAV_RESULT_ACCEPTED,
                "{fw:?}"
            );
            assert!(a.armed());
            assert_eq!(disarm(&mut a, FORCE_MAGIC), MavResult::MAV_RESULT_ACCEPTED);
            assert_eq!(step(&mut a, t + 0.3, &flying(1.0), false), Control::Off);
            let mut b = ready(fw);
            let land = ask(&mut b, t, MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]);
            assert_eq!(land, MavResult::MAV_RESULT_ACCEPTED);
            assert_ne!(
                arm(&mut b, t),
                MavResult::MAV_RESULT_ACCEPTED,
                "{fw:?} armed in land"
            );
        }
    }

    #[test]
    fn ardupilot_brake_holds_where_it_is_and_refuses_arming() {
        let mut a = ready(Firmware::ArduCopter);
        let t = ESTIMATOR_START;
        set_mode(&mut a, t, Mode::CopterGuided);
        arm(&mut a, t);
        let mut air = flying(1.0);
        step(&mut a, t, &air, false);
        send(&mut a, t, &position([5.0, 5.0, -2.0]));
        air.p.x = 1.4;
        step(&mut a, t + 0.1, &air, false);
        // MAVSDK's Hold (and Offboard.stop) on ArduPilot: BRAKE, 17
        let r = ask(
            &mut a,
            t + 0.1,
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 17.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(heartbeat(&a).custom_mode, 17);
        assert_eq!(
            fly(step(&mut a, t + 0.2, &air, false)).p,
            [Some(1.4), Some(2.0), Some(1.0)]
        );
        let mut b = ready(Firmware::ArduCopter);
        set_mode(&mut b, t, Mode::CopterBrake);
        assert_eq!(arm(&mut b, t), MavResult::MAV_RESULT_FAILED);
    }

    #[test]
    fn an_armed_vehicle_that_does_not_take_off_disarms() {
        // PX4 after COM_DISARM_PRFLT = 10 s, ArduCopter after DISARM_DELAY = 10 s
        for fw in [Firmware::Px4, Firmware::ArduCopter] {
            let mut a = ready(fw);
            let t = ESTIMATOR_START;
            arm(&mut a, t);
            assert_eq!(step(&mut a, t + 9.9, &ground(), true), Control::Idle);
            assert_eq!(
                step(&mut a, t + 10.05, &ground(), true),
                Control::Off,
                "{fw:?}"
            );
            assert!(!a.armed());
        }
    }

    #[test]
    fn land_descends_and_disarms_after_touchdown() {
        // PX4: COM_DISARM_LAND = 2 s after the land detector's 1 s; ArduCopter: on landing
        for (fw, rate, disarm_after) in
            [(Firmware::Px4, 0.7, 3.0), (Firmware::ArduCopter, 0.5, 1.0)]
        {
            let mut a = ready(fw);
            let t = ESTIMATOR_START;
            arm(&mut a, t);
            step(&mut a, t, &flying(1.0), false);
            assert_eq!(
                ask(&mut a, t, MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]),
                MavResult::MAV_RESULT_ACCEPTED
            );
            let sp = fly(step(&mut a, t + 1.0, &flying(0.5), false));
            assert!(
                (sp.p[2].unwrap() - (1.0 - rate)).abs() < 1e-9,
                "{fw:?} {sp:?}"
            );
            assert_eq!(sp.v[2], Some(-rate));
            // touchdown at t + 2: landed a second later, then disarmed
            let mut k = t + 2.0;
            while k < t + 2.0 + disarm_after - 0.05 {
                step(&mut a, k, &ground(), true);
                assert!(a.armed(), "{fw:?} at {k}");
                k += 0.01;
            }
            step(&mut a, t + 2.0 + disarm_after + 0.02, &ground(), true);
            assert!(!a.armed(), "{fw:?}");
            assert_eq!(a.landed_state(), MavLandedState::MAV_LANDED_STATE_ON_GROUND);
        }
    }

    #[test]
    fn refusals_and_failsafes_go_out_as_statustexts() {
        let mut a = autopilot(Firmware::Px4);
        assert_ne!(arm(&mut a, 0.1), MavResult::MAV_RESULT_ACCEPTED);
        let mut out = Vec::new();
        a.update(0.2, &ground(), true, &mut out);
        let texts: Vec<_> = out
            .iter()
            .filter_map(|m| match m {
                MavMessage::STATUSTEXT(s) => {
                    Some((s.severity, s.text.to_str().unwrap_or("").to_string()))
                }
                _ => None,
            })
            .collect();
        assert_eq!(texts.len(), 1, "{texts:?}");
        assert_eq!(texts[0].0, MavSeverity::MAV_SEVERITY_WARNING);
        assert!(texts[0].1.contains("no position estimate"));
        // once only
        out.clear();
        a.update(0.3, &ground(), true, &mut out);
        assert!(!out.iter().any(|m| matches!(m, MavMessage::STATUSTEXT(_))));
        assert_eq!(a.take_log().len(), 1);
    }

    #[test]
    fn the_parameter_list_holds_the_autopilots_own_names() {
        let mut a = ready(Firmware::ArduCopter);
        let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: SYS,
            target_component: 1,
        });
        let out = send(&mut a, 1.0, &list);
        let names: Vec<String> = out
            .iter()
            .filter_map(|m| match m {
                MavMessage::PARAM_VALUE(v) => Some(param_name(&v.param_id)),
                _ => None,
            })
            .collect();
        assert_eq!(
            names,
            [
                "DISARM_DELAY",
                "GUID_TIMEOUT",
                "LAND_SPEED",
                "WPNAV_SPEED_UP"
            ]
        );
        let read = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: SYS,
            target_component: 1,
            param_id: CharArray::from("COM_OF_LOSS_T"),
        });
        assert!(
            send(&mut a, 1.0, &read).is_empty(),
            "a PX4 name on ArduPilot: no answer"
        );
    }
}
