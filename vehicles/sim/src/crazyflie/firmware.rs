//! One simulated Crazyflie 2.1's firmware, as far as CRTP shows it: the link, platform and
//! memory answers cflib asks for while it connects, the log and parameter subsystems, the
//! commanders (streamed setpoints and the high-level planner) with their priorities, the
//! supervisor (arming, emergency stop, the commander watchdog, flying and landed) and the
//! battery. Pure: packets in, packets out, and at every step the control the motors get.
//!
//! Every rule cites the firmware file (crazyflie-firmware, `src/...`, `docs/...`) or the
//! cflib 0.1.34 file it follows, as `/work/notes/crtp-protocol.md` records them.
//!
//! Positions here are the vehicle's own estimate: the true state expressed in its frame,
//! the world minus its `origin` (a positioning system's frame, ENU, yaw 0 along +x).

use std::collections::BTreeMap;

use crtp::commander::{self, Setpoint as Stream};
use crtp::high_level::{self, Command as Hl};
use crtp::log::{self, Control as LogControl};
use crtp::packet::{link_source_answer, LINK_ECHO, LINK_SOURCE};
use crtp::param::{self, Request as ParamRequest};
use crtp::supervisor::{self, bits};
use crtp::toc::{self, Subsystem, VarType, PARAM_CORE, PARAM_READ_ONLY};
use crtp::{platform, Packet, Port};
use nalgebra::{Vector3, Vector4};
use vehicle::frame::{wrap_pi, yaw_enu};
use vehicle::{Setpoint, State};

use super::planner::{End, Eval, Trajectory};

/// errno values of the firmware's answers (`errno.h` as cflib's `Log._err_codes` names them)
const ENOENT: u8 = 2;
const E2BIG: u8 = 7;
const ENOEXEC: u8 = 8;
const ENOMEM: u8 = 12;
const EACCES: u8 = 13;
const EBUSY: u8 = 16;
const EEXIST: u8 = 17;
const EINVAL: u8 = 22;

/// `LOG_MAX_BLOCKS` and `LOG_MAX_OPS` (`log.c`), which the log TOC's info reports.
const LOG_MAX_BLOCKS: u8 = 16;
const LOG_MAX_OPS: u8 = 128;

/// The param type byte's `PARAM_EXTENDED` flag (`param.h`): a persistent parameter,
/// whose extended type cflib asks for while it connects.
const PARAM_EXTENDED: u8 = 0x10;

/// The high-level commander's rate (`RATE_HL_COMMANDER`, 100 Hz): it writes its setpoint
/// every 10 ms (`crtp_commander_high_level.c`).
pub const HL_PERIOD: f64 = 0.01;
/// The commander watchdog's first limit (`supervisor.c`: `COMMANDER_WDT_TIMEOUT_STABILIZE`,
/// 500 ms): a flying vehicle whose setpoint is older levels out, its height kept.
pub const WATCHDOG_LEVEL: f64 = 0.5;
/// The second (`COMMANDER_WDT_TIMEOUT_SHUTDOWN`, 2000 ms): motors off and locked.
pub const WATCHDOG_SHUTDOWN: f64 = 2.0;
/// `IS_FLYING_HYSTERESIS_THRESHOLD` (`supervisor.c`, 2000 ms): flying means the motors ran
/// within this long.
pub const FLYING_HYSTERESIS: f64 = 2.0;
/// `LANDING_TIMEOUT_MS` (`platform_defaults.h`, 3000 ms): landed this long, the supervisor
/// resets (and a Crazyflie 2.1, auto-arming, arms again).
pub const LANDED_TIMEOUT: f64 = 3.0;
/// `DEFAULT_EMERGENCY_STOP_WATCHDOG_TIMEOUT` (`supervisor.c`, 1000 ms): once armed by a
/// first `9D 04`, the emergency-stop watchdog stops the motors unless renewed this often.
pub const ESTOP_WATCHDOG: f64 = 1.0;
/// `MIN_THRUST` of the legacy RPYT setpoint (`crtp_commander_rpyt.c`): below it, 0.
const RPYT_MIN_THRUST: u16 = 1000;
/// The firmware version text the platform answers (`GET_FIRMWARE`).
pub const FIRMWARE_TEXT: &str = "2025.02 vehicle-sim";
/// The device type text (`GET_DEVICE_TYPE`, `platformGetDeviceTypeString`).
pub const DEVICE_TYPE: &str = "CF21";
/// `pm.c`'s `PM_BAT_LOW_VOLTAGE` (3.2 V): `pm.state` says low power below it.
pub const LOW_POWER_VOLTS: f64 = 3.2;

/// The setpoint priorities (`commander.h`): a setpoint is taken iff its priority is at
/// least the current one.
const PRIORITY_DISABLE: u8 = 0;
const PRIORITY_HIGHLEVEL: u8 = 1;
const PRIORITY_CRTP: u8 = 2;

/// The simulated battery: a 1S LiPo whose open-circuit voltage falls linearly from 4.2 V
/// full to 3.0 V empty with the charge drawn, and whose terminal voltage (what `pm.vbat`
/// logs) sags by the current through its internal resistance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryOptions {
    /// the open-circuit voltage at start, V (4.2 full)
    pub start_volts: f64,
    /// capacity, mAh (a Crazyflie 2.1's: 250; smaller drains faster)
    pub capacity_mah: f64,
}

impl Default for BatteryOptions {
    fn default() -> Self {
        Self {
            start_volts: 4.1,
            capacity_mah: 250.0,
        }
    }
}

/// The battery's state.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Battery {
    /// 0 (empty) to 1 (full)
    charge: f64,
    capacity_as: f64,
    volts: f64,
}

/// What a Crazyflie 2.1 draws: the electronics, and at hover about 2 A (a 250 mAh pack
/// lasts some 7 minutes), the rotors' power growing as thrust^1.5 (momentum theory).
const IDLE_AMPS: f64 = 0.15;
const HOVER_AMPS: f64 = 2.1;
const INTERNAL_OHMS: f64 = 0.15;

impl Battery {
    fn new(o: &BatteryOptions) -> Self {
        let charge = ((o.start_volts - 3.0) / 1.2).clamp(0.0, 1.0);
        Self {
            charge,
            capacity_as: (o.capacity_mah.max(1e-3)) * 3.6,
            volts: 3.0 + 1.2 * charge - INTERNAL_OHMS * IDLE_AMPS,
        }
    }

    /// `dt` seconds at `thrust` times the weight.
    fn draw(&mut self, dt: f64, thrust: f64) {
        let amps = IDLE_AMPS + HOVER_AMPS * thrust.max(0.0).powf(1.5);
        self.charge = (self.charge - amps * dt / self.capacity_as).max(0.0);
        self.volts = 3.0 + 1.2 * self.charge - INTERNAL_OHMS * amps;
    }
}

/// How a simulated Crazyflie is built.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Options {
    /// its battery
    pub battery: BatteryOptions,
    /// a build that needs the arming request (`CONFIG_MOTORS_REQUIRE_ARMING`, a brushless
    /// Crazyflie); a Crazyflie 2.1 arms itself (`supervisor.c`: `AUTO_ARMING`)
    pub require_arming: bool,
}

/// What the motors do at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Control {
    /// motors stopped
    Off,
    /// the SE3 controller tracks this setpoint (world frame, ENU)
    Fly(Setpoint),
}

/// The supervisor's states that matter here (`supervisor_state_machine.h`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SupervisorState {
    /// pre-flight checks passed, waiting to be armed
    PreFlChecksPassed,
    /// armed, not flying
    ReadyToFly,
    /// flying
    Flying,
    /// flying, the streamed setpoint older than 500 ms: levelling out
    WarningLevelOut,
    /// came down; resets after [`LANDED_TIMEOUT`]
    Landed,
    /// motors off until restarted (emergency stop, the watchdog's 2 s)
    Locked,
}

impl SupervisorState {
    /// `supervisorCanFly`: setpoints are flown in these states.
    pub fn can_fly(self) -> bool {
        matches!(
            self,
            Self::ReadyToFly | Self::Flying | Self::WarningLevelOut | Self::Landed
        )
    }
}

/// The high-level planner's state (`planner.h`: `TRAJECTORY_STATE_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlannerState {
    /// stopped: the commander sends a null setpoint (motors off)
    Idle,
    /// flying a trajectory (and hovering at its end)
    Flying,
    /// landing; idle when the descent ends
    Landing,
}

/// What the single-slot setpoint queue holds (`commander.c`).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Commanded {
    /// the null setpoint: motors off
    Null,
    /// position, velocity, acceleration, yaw (own frame)
    Track(Setpoint),
    /// the legacy attitude setpoint (degrees, degrees/s, 0..65535)
    Rpyt {
        roll: f64,
        pitch: f64,
        yaw_rate: f64,
        thrust: u16,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Slot {
    sp: Commanded,
    priority: u8,
    at: f64,
}

/// A log TOC entry: what the vehicle can log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogVar {
    /// `stateEstimate.x`, `.y`, `.z`: m, own frame
    Position(usize),
    /// `stateEstimate.vx`, `.vy`, `.vz`: m/s
    Velocity(usize),
    /// `stateEstimate.yaw`: degrees
    Yaw,
    /// `pm.vbat`: V
    Vbat,
    /// `pm.state`: 0 on battery, 3 low power
    PmState,
    /// `supervisor.info`: the state bitfield
    SupervisorInfo,
}

/// The log TOC: `(group, name, type, variable)`. The first eight are the ids cflib 0.1.34
/// was verified against (`/work/notes/cflib_vectors.py`); types as `log.c` sends them
/// (`LOG_FLOAT` 7, `LOG_UINT16` 2, `LOG_INT8` 4, no flags).
pub const LOG_TOC: &[(&str, &str, VarType, LogVar)] = &[
    ("stateEstimate", "x", VarType::F32, LogVar::Position(0)),
    ("stateEstimate", "y", VarType::F32, LogVar::Position(1)),
    ("stateEstimate", "z", VarType::F32, LogVar::Position(2)),
    ("stateEstimate", "vx", VarType::F32, LogVar::Velocity(0)),
    ("stateEstimate", "vy", VarType::F32, LogVar::Velocity(1)),
    ("stateEstimate", "vz", VarType::F32, LogVar::Velocity(2)),
    ("pm", "vbat", VarType::F32, LogVar::Vbat),
    ("supervisor", "info", VarType::U16, LogVar::SupervisorInfo),
    ("stateEstimate", "yaw", VarType::F32, LogVar::Yaw),
    ("pm", "state", VarType::I8, LogVar::PmState),
];

/// A parameter the vehicle has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamVar {
    /// `commander.enHighLevel`: deprecated, changes nothing (`commander.c`)
    EnHighLevel,
    /// `hlCommander.groupmask`: the high-level commander's group mask
    GroupMask,
    /// `hlCommander.vtoff`, m/s (the with-velocity take-off's)
    Vtoff,
    /// `hlCommander.vland`, m/s
    Vland,
    /// `stabilizer.stop`: non-zero is the emergency stop (`stabilizer.c`)
    Stop,
    /// `supervisor.prefltTimeout`, ms (persistent: an extended type)
    PreflightTimeout,
    /// `firmware.revision0`, read only
    Revision,
}

/// The param TOC: `(group, name, type byte, default, variable)`, type bytes as
/// `param_logic.c` sends them (`param.h`: size, float, unsigned, extended, core, read only).
pub const PARAM_TOC: &[(&str, &str, u8, f64, ParamVar)] = &[
    (
        "commander",
        "enHighLevel",
        0x08 | PARAM_CORE,
        0.0,
        ParamVar::EnHighLevel,
    ),
    (
        "hlCommander",
        "groupmask",
        0x08 | PARAM_CORE,
        0.0,
        ParamVar::GroupMask,
    ),
    (
        "hlCommander",
        "vtoff",
        0x06 | PARAM_CORE,
        0.5,
        ParamVar::Vtoff,
    ),
    (
        "hlCommander",
        "vland",
        0x06 | PARAM_CORE,
        0.5,
        ParamVar::Vland,
    ),
    ("stabilizer", "stop", 0x08 | PARAM_CORE, 0.0, ParamVar::Stop),
    (
        "supervisor",
        "prefltTimeout",
        0x09 | PARAM_EXTENDED,
        30000.0,
        ParamVar::PreflightTimeout,
    ),
    (
        "firmware",
        "revision0",
        0x0A | PARAM_READ_ONLY,
        20_250_200.0,
        ParamVar::Revision,
    ),
];

/// A log block: its variables (TOC id, fetch type), its period, when it is due.
#[derive(Debug, Clone, PartialEq)]
struct Block {
    vars: Vec<(VarType, u16)>,
    period: f64,
    next: Option<f64>,
}

/// The vehicle's estimate, own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Estimate {
    p: Vector3<f64>,
    v: Vector3<f64>,
    yaw: f64,
}

/// One Crazyflie's firmware.
#[derive(Debug, Clone)]
pub struct Firmware {
    opts: Options,
    origin: Vector3<f64>,
    now: f64,
    est: Estimate,
    battery: Battery,
    params: Vec<f64>,
    blocks: BTreeMap<u8, Block>,
    slot: Slot,
    thrust_locked: bool,
    planner: PlannerState,
    traj: Option<Trajectory>,
    hl_next: f64,
    /// the high-level commander's idea of where it is (`pos`, `vel`, `yaw` of
    /// `crtp_commander_high_level.c`)
    hl: Eval,
    state: SupervisorState,
    armed: bool,
    motors_at: Option<f64>,
    landed_at: f64,
    estop_watchdog: Option<f64>,
    log: Vec<String>,
}

impl Firmware {
    /// A Crazyflie whose estimate's origin is `origin` (world), at `state`, just booted:
    /// the planner idle, the null setpoint at priority `DISABLE` (`commander.c`), motors
    /// off; armed unless its build needs the request.
    pub fn new(opts: Options, origin: Vector3<f64>, state: &State) -> Self {
        let est = estimate(state, &origin);
        Self {
            opts,
            origin,
            now: 0.0,
            est,
            battery: Battery::new(&opts.battery),
            params: PARAM_TOC.iter().map(|p| p.3).collect(),
            blocks: BTreeMap::new(),
            slot: Slot {
                sp: Commanded::Null,
                priority: PRIORITY_DISABLE,
                at: 0.0,
            },
            thrust_locked: true,
            planner: PlannerState::Idle,
            traj: None,
            hl_next: 0.0,
            hl: Eval {
                p: est.p,
                v: Vector3::zeros(),
                a: Vector3::zeros(),
                yaw: est.yaw,
                yaw_rate: 0.0,
            },
            state: if opts.require_arming {
                SupervisorState::PreFlChecksPassed
            } else {
                SupervisorState::ReadyToFly
            },
            armed: !opts.require_arming,
            motors_at: None,
            landed_at: 0.0,
            estop_watchdog: None,
            log: Vec::new(),
        }
    }

    /// The supervisor's state.
    pub fn supervisor(&self) -> SupervisorState {
        self.state
    }

    /// The planner's state.
    pub fn planner(&self) -> PlannerState {
        self.planner
    }

    /// The battery's terminal voltage, V (`pm.vbat`).
    pub fn vbat(&self) -> f64 {
        self.battery.volts
    }

    /// What it did since the last call, for the console.
    pub fn take_log(&mut self) -> Vec<String> {
        std::mem::take(&mut self.log)
    }

    fn param(&self, v: ParamVar) -> f64 {
        PARAM_TOC
            .iter()
            .position(|p| p.4 == v)
            .map_or(0.0, |i| self.params[i])
    }

    fn set_param(&mut self, v: ParamVar, x: f64) {
        if let Some(i) = PARAM_TOC.iter().position(|p| p.4 == v) {
            self.params[i] = x;
        }
    }

    fn group_mask(&self) -> u8 {
        self.param(ParamVar::GroupMask) as u8
    }

    /// The supervisor's bitfield (`supervisor.c: updateLogData`).
    pub fn info(&self) -> u16 {
        let mut b = 0;
        if self.state == SupervisorState::PreFlChecksPassed {
            b |= bits::CAN_BE_ARMED;
        }
        if self.armed {
            b |= bits::IS_ARMED;
        }
        if !self.opts.require_arming {
            b |= bits::AUTO_ARM;
        }
        if self.state.can_fly() {
            b |= bits::CAN_FLY;
        }
        if matches!(
            self.state,
            SupervisorState::Flying | SupervisorState::WarningLevelOut
        ) {
            b |= bits::IS_FLYING;
        }
        if self.state == SupervisorState::Locked {
            b |= bits::IS_LOCKED;
        }
        match self.planner {
            PlannerState::Flying | PlannerState::Landing => {
                b |= bits::HL_CONTROL_ACTIVE;
                if self.traj.as_ref().is_some_and(|t| t.finished(self.now)) {
                    b |= bits::HL_TRAJ_FINISHED;
                }
            }
            PlannerState::Idle => {}
        }
        b
    }

    /// A packet from the ground at time `t`; the answers go to `out`.
    pub fn receive(&mut self, t: f64, p: &Packet, out: &mut Vec<Packet>) {
        self.now = t;
        match p.known_port() {
            Some(Port::Link) => self.link(p, out),
            Some(Port::Platform) => self.platform(p, out),
            // crtp_mem.c: no memories (no decks, no EEPROM), so cflib asks no more
            Some(Port::Mem) if platform::is_mem_count_request(p) => {
                out.push(platform::mem_count_answer(0));
            }
            Some(Port::Log) => self.log_packet(p, out),
            Some(Port::Param) => self.param_packet(p, out),
            Some(Port::Commander | Port::CommanderGeneric) => self.commander(p),
            Some(Port::SetpointHl) => self.high_level(p, out),
            Some(Port::Supervisor | Port::Localization) => self.supervisor_packet(p, out),
            _ => {}
        }
    }

    /// `crtpservice.c`: echo on channel 0 (cflib's latency pings), the source text on 1,
    /// the sink (2) and null packets (3, `CRTP_IS_NULL_PACKET`) dropped.
    fn link(&mut self, p: &Packet, out: &mut Vec<Packet>) {
        match p.channel {
            LINK_ECHO => out.push(p.clone()),
            LINK_SOURCE => out.push(link_source_answer()),
            _ => {}
        }
    }

    /// `platformservice.c`: the version channel (protocol 12, the firmware and device
    /// texts) and the pre-12 arming request on the command channel.
    fn platform(&mut self, p: &Packet, out: &mut Vec<Packet>) {
        if let Some(cmd) = platform::decode_version_request(p) {
            match cmd {
                platform::GET_PROTOCOL => {
                    out.push(platform::protocol_answer(platform::PROTOCOL_VERSION))
                }
                platform::GET_FIRMWARE => out.push(platform::text_answer(cmd, FIRMWARE_TEXT)),
                platform::GET_DEVICE_TYPE => out.push(platform::text_answer(cmd, DEVICE_TYPE)),
                _ => {}
            }
            return;
        }
        if let Ok(supervisor::Command::Arm(arm)) = supervisor::decode(p) {
            let (ok, armed) = self.arm(arm);
            out.push(platform::legacy_arm_answer(ok, armed));
        }
    }

    /// `crtp_supervisor.c`: arming (answered `81 success armed`), the emergency stop and
    /// its watchdog (no answer), the state query; and their pre-12 forms on the
    /// localization port (`crtp_localization_service.c` forwards them).
    fn supervisor_packet(&mut self, p: &Packet, out: &mut Vec<Packet>) {
        if supervisor::is_state_request(p) {
            out.push(supervisor::state_answer(self.info()));
            return;
        }
        match supervisor::decode(p) {
            Ok(supervisor::Command::Arm(arm)) => {
                let (ok, armed) = self.arm(arm);
                out.push(supervisor::arm_answer(ok, armed));
            }
            Ok(supervisor::Command::EmergencyStop) => self.emergency_stop("the emergency stop"),
            Ok(supervisor::Command::EmergencyStopWatchdog) => {
                self.estop_watchdog = Some(self.now);
            }
            Err(_) => {}
        }
    }

    /// `supervisor.c: supervisorRequestArming`: arming succeeds in PreFlChecksPassed (or
    /// armed already); disarming always (an auto-arming build arms itself again at its
    /// next pass, as the state machine's PreFlChecksPassed does).
    fn arm(&mut self, arm: bool) -> (bool, bool) {
        if arm {
            let ok = self.armed || self.state == SupervisorState::PreFlChecksPassed;
            if ok && !self.armed {
                self.armed = true;
                self.state = SupervisorState::ReadyToFly;
                self.log.push("armed".into());
            }
            (ok, self.armed)
        } else {
            if self.armed && self.state != SupervisorState::Locked {
                self.armed = false;
                self.state = SupervisorState::PreFlChecksPassed;
                self.log.push("disarmed".into());
            }
            (true, self.armed)
        }
    }

    /// `supervisor.c`: the emergency stop (CRTP `03`, the e-stop watchdog, `stabilizer.stop`)
    /// goes through ExceptFreeFall to Locked: motors off, latching until restarted.
    fn emergency_stop(&mut self, why: &str) {
        if self.state != SupervisorState::Locked {
            self.log
                .push(format!("{why}: motors off, locked until restarted"));
        }
        self.state = SupervisorState::Locked;
        self.stop_planner();
    }

    fn stop_planner(&mut self) {
        self.planner = PlannerState::Idle;
        self.traj = None;
    }

    /// `commander.c: commanderSetSetpoint`: taken iff `priority` is at least the current
    /// one, timestamped, the single slot overwritten; a priority above the high-level
    /// commander's stops its planner (`crtpCommanderHighLevelStop`).
    fn set_setpoint(&mut self, sp: Commanded, priority: u8) {
        if priority >= self.slot.priority {
            self.slot = Slot {
                sp,
                priority,
                at: self.now,
            };
            if priority > PRIORITY_HIGHLEVEL && self.planner != PlannerState::Idle {
                self.stop_planner();
                self.log
                    .push("a streamed setpoint took over from the high-level commander".into());
            }
        }
    }

    /// `crtp_commander.c`, `crtp_commander_generic.c`, `crtp_commander_rpyt.c`: streamed
    /// setpoints at `COMMANDER_PRIORITY_CRTP`, and the setpoint-stop notice.
    fn commander(&mut self, p: &Packet) {
        let Ok(sp) = commander::decode(p) else {
            return;
        };
        let c = match sp {
            // the setpoint struct is zeroed before decoding: all modes off, thrust 0
            Stream::Stop => Commanded::Null,
            Stream::FullState(f) => {
                // fullStateDecoder: position, velocity, acceleration absolute; the
                // attitude's yaw (the controller makes its own roll and pitch from the
                // acceleration); the rates as mrad/s, of which the yaw rate is flown
                let mut sp =
                    Setpoint::full(Vector3::from(f.p), Vector3::from(f.v), Vector3::from(f.a));
                let [x, y, z, w] = f.q;
                sp.yaw = yaw_enu(&Vector4::new(w, x, y, z));
                sp.yaw_rate = f.rates[2];
                Commanded::Track(sp)
            }
            Stream::Position { p, yaw_deg } => {
                // positionDecoder: position absolute, velocity and acceleration zero, yaw
                // absolute in degrees
                let mut sp = Setpoint::full(
                    Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])),
                    Vector3::zeros(),
                    Vector3::zeros(),
                );
                sp.yaw = f64::from(yaw_deg).to_radians();
                Commanded::Track(sp)
            }
            Stream::NotifySetpointStop { .. } => {
                // notifySetpointsStopDecoder ignores the milliseconds and calls
                // commanderRelaxPriority: the high-level commander is told the state and
                // the priority drops to LOWEST
                self.hl = Eval {
                    p: self.est.p,
                    v: self.est.v,
                    a: Vector3::zeros(),
                    yaw: self.est.yaw,
                    yaw_rate: 0.0,
                };
                self.slot.priority = PRIORITY_HIGHLEVEL;
                return;
            }
            Stream::Rpyt {
                roll,
                pitch,
                yaw_rate,
                thrust,
            } => {
                // the thrust is locked until one packet with thrust 0 arrives
                if thrust == 0 {
                    self.thrust_locked = false;
                }
                let thrust = if self.thrust_locked || thrust < RPYT_MIN_THRUST {
                    0
                } else {
                    thrust
                };
                if thrust == 0 {
                    Commanded::Null
                } else {
                    Commanded::Rpyt {
                        roll: f64::from(roll),
                        // cflib sends -pitch; the firmware's legacy pitch is inverted back
                        pitch: -f64::from(pitch),
                        yaw_rate: f64::from(yaw_rate),
                        thrust,
                    }
                }
            }
            // other generic types (velocity, hover, z-distance, manual) are not flown
            // by this simulation: the firmware would; here they stop the motors as an
            // unknown type does (the zeroed setpoint)
            Stream::Other(n) => {
                self.log.push(format!(
                    "generic setpoint type {n} is not simulated: taken as the zeroed setpoint (motors off)"
                ));
                Commanded::Null
            }
        };
        self.set_setpoint(c, PRIORITY_CRTP);
    }

    /// `crtp_commander_high_level.c: handleCommand`: every command answered with its
    /// first three bytes and a result; blocked (`EBUSY`) while the supervisor does not
    /// let it fly; a command for other groups does nothing (`isInGroup`).
    fn high_level(&mut self, p: &Packet, out: &mut Vec<Packet>) {
        let Ok(cmd) = high_level::decode(p) else {
            if !p.data.is_empty() {
                out.push(high_level::answer(p, ENOEXEC));
            }
            return;
        };
        let mask = self.group_mask();
        let in_group = |g: u8| g == 0 || (g & mask) != 0;
        let can_fly = self.state.can_fly();
        let result = match cmd {
            Hl::SetGroupMask(m) => {
                self.set_param(ParamVar::GroupMask, f64::from(m));
                0
            }
            Hl::Stop { group } => {
                if in_group(group) {
                    self.stop_planner();
                }
                0
            }
            Hl::Takeoff { group, .. } | Hl::Land { group, .. } | Hl::GoTo { group, .. }
                if !in_group(group) =>
            {
                0
            }
            Hl::Takeoff { .. } | Hl::Land { .. } | Hl::GoTo { .. } if !can_fly => EBUSY,
            Hl::Takeoff {
                height,
                yaw,
                use_current_yaw,
                duration,
                ..
            } => {
                // plan_takeoff: only from IDLE, from pos at rest to (x, y, height)
                if self.planner != PlannerState::Idle {
                    1
                } else {
                    self.plan_vertical(
                        height,
                        yaw,
                        use_current_yaw,
                        duration,
                        PlannerState::Flying,
                    );
                    self.log
                        .push(format!("take-off to {height:.2} m in {duration:.1} s"));
                    0
                }
            }
            Hl::Land {
                height,
                yaw,
                use_current_yaw,
                duration,
                ..
            } => {
                // plan_land: refused only while landing; from pos at rest
                if self.planner == PlannerState::Landing {
                    1
                } else {
                    self.plan_vertical(
                        height,
                        yaw,
                        use_current_yaw,
                        duration,
                        PlannerState::Landing,
                    );
                    self.log
                        .push(format!("landing to {height:.2} m in {duration:.1} s"));
                    0
                }
            }
            Hl::GoTo {
                relative,
                linear,
                p: goal,
                yaw,
                duration,
                ..
            } => {
                // plan_go_to_from: from idle at the last pos, vel, yaw with acc 0,
                // otherwise from the trajectory where it is now (a smooth re-plan)
                let from = match (&self.traj, self.planner) {
                    (Some(tr), PlannerState::Flying | PlannerState::Landing) => {
                        let e = tr.eval(self.now);
                        End {
                            p: e.p,
                            v: e.v,
                            a: e.a,
                            yaw: e.yaw,
                        }
                    }
                    _ => End {
                        p: self.hl.p,
                        v: self.hl.v,
                        a: Vector3::zeros(),
                        yaw: self.hl.yaw,
                    },
                };
                let mut to =
                    Vector3::new(f64::from(goal[0]), f64::from(goal[1]), f64::from(goal[2]));
                let mut yaw1 = f64::from(yaw);
                if relative {
                    to += from.p;
                    yaw1 += from.yaw;
                }
                let d = f64::from(duration);
                let (v0, v1) = if linear && d > 0.0 {
                    let v = (to - from.p) / d;
                    (v, v)
                } else {
                    (from.v, Vector3::zeros())
                };
                self.plan(
                    End { v: v0, ..from },
                    End {
                        v: v1,
                        ..End::rest(to, yaw1)
                    },
                    d,
                    PlannerState::Flying,
                );
                self.log.push(format!(
                    "go to ({:.2}, {:.2}, {:.2}) in {d:.1} s",
                    to.x, to.y, to.z
                ));
                0
            }
            Hl::Other(_) => ENOEXEC,
        };
        out.push(high_level::answer(p, result));
    }

    fn plan(&mut self, from: End, to: End, duration: f64, state: PlannerState) {
        self.traj = Some(Trajectory::plan(self.now, from, to, duration));
        self.planner = state;
    }

    /// The take-off's and the landing's plan (`plan_takeoff`, `plan_land`): from where the
    /// planner is, at rest, straight up or down to `height` over `duration`, turning to
    /// `yaw` unless `use_current_yaw`.
    fn plan_vertical(
        &mut self,
        height: f32,
        yaw: f32,
        use_current_yaw: bool,
        duration: f32,
        state: PlannerState,
    ) {
        let yaw1 = if use_current_yaw {
            self.hl.yaw
        } else {
            f64::from(yaw)
        };
        let goal = Vector3::new(self.hl.p.x, self.hl.p.y, f64::from(height));
        self.plan(
            End::rest(self.hl.p, self.hl.yaw),
            End::rest(goal, yaw1),
            f64::from(duration),
            state,
        );
    }

    /// `log.c`: the TOC (v2), and the control commands, each answered `[cmd, block,
    /// errno]`.
    fn log_packet(&mut self, p: &Packet, out: &mut Vec<Packet>) {
        match p.channel {
            toc::CHANNEL => match toc::decode_request(Subsystem::Log, p) {
                Ok(toc::Request::Info) => out.push(toc::info_answer(
                    Subsystem::Log,
                    &toc::Info {
                        count: LOG_TOC.len() as u16,
                        crc: log_toc_crc(),
                        limits: Some((LOG_MAX_BLOCKS, LOG_MAX_OPS)),
                    },
                )),
                Ok(toc::Request::Item(id)) => {
                    // out of range: the firmware answers the command alone
                    out.push(match LOG_TOC.get(usize::from(id)) {
                        Some((g, n, ty, _)) => toc::item_answer(
                            Subsystem::Log,
                            &toc::Item {
                                id,
                                type_byte: ty.code(Subsystem::Log),
                                group: (*g).into(),
                                name: (*n).into(),
                            },
                        ),
                        None => Packet::new(Port::Log, toc::CHANNEL, vec![toc::ITEM_V2]),
                    })
                }
                Err(_) => {}
            },
            log::CONTROL => match log::decode(p) {
                Ok(c) => {
                    let errno = self.log_control(&c);
                    out.push(log::answer(&c, errno));
                }
                Err(_) => {
                    // CREATE and APPEND v1 are gone from current firmware (ENOEXEC)
                    if let Some(&cmd) = p.data.first() {
                        let block = p.data.get(1).copied().unwrap_or(0);
                        let errno = if matches!(cmd, log::CREATE_BLOCK_V2 | log::APPEND_BLOCK_V2) {
                            ENOENT
                        } else {
                            ENOEXEC
                        };
                        out.push(log::answer_to(cmd, block, errno));
                    }
                }
            },
            _ => {}
        }
    }

    fn log_control(&mut self, c: &LogControl) -> u8 {
        let ops: usize = self.blocks.values().map(|b| b.vars.len()).sum();
        let fits =
            |vars: &[(VarType, u16)]| vars.iter().all(|(_, id)| usize::from(*id) < LOG_TOC.len());
        let bytes = |vars: &[(VarType, u16)]| vars.iter().map(|(t, _)| t.size()).sum::<usize>();
        match c {
            LogControl::Create { block, vars } => {
                if self.blocks.contains_key(block) {
                    EEXIST
                } else if self.blocks.len() >= usize::from(LOG_MAX_BLOCKS)
                    || ops + vars.len() > usize::from(LOG_MAX_OPS)
                {
                    ENOMEM
                } else if !fits(vars) {
                    ENOENT
                } else if bytes(vars) > log::MAX_BLOCK_BYTES {
                    E2BIG
                } else {
                    self.blocks.insert(
                        *block,
                        Block {
                            vars: vars.clone(),
                            period: 0.1,
                            next: None,
                        },
                    );
                    0
                }
            }
            LogControl::Append { block, vars } => {
                let Some(b) = self.blocks.get(block) else {
                    return ENOENT;
                };
                if ops + vars.len() > usize::from(LOG_MAX_OPS) {
                    ENOMEM
                } else if !fits(vars) {
                    ENOENT
                } else if bytes(&b.vars) + bytes(vars) > log::MAX_BLOCK_BYTES {
                    E2BIG
                } else {
                    if let Some(b) = self.blocks.get_mut(block) {
                        b.vars.extend_from_slice(vars);
                    }
                    0
                }
            }
            LogControl::Delete(b) => {
                if self.blocks.remove(b).is_some() {
                    0
                } else {
                    ENOENT
                }
            }
            LogControl::Start { block, period_10ms } => match self.blocks.get_mut(block) {
                Some(b) => {
                    // logStartBlock(id, data[2] * 10): the timer's first tick one period on
                    b.period = f64::from((*period_10ms).max(1)) * 0.01;
                    b.next = Some(self.now + b.period);
                    0
                }
                None => ENOENT,
            },
            LogControl::Stop(b) => match self.blocks.get_mut(b) {
                Some(b) => {
                    b.next = None;
                    0
                }
                None => ENOENT,
            },
            LogControl::Reset => {
                self.blocks.clear();
                0
            }
        }
    }

    fn log_value(&self, v: LogVar) -> f64 {
        match v {
            LogVar::Position(r) => self.est.p[r],
            LogVar::Velocity(r) => self.est.v[r],
            LogVar::Yaw => self.est.yaw.to_degrees(),
            LogVar::Vbat => self.battery.volts,
            LogVar::PmState => {
                if self.battery.volts < LOW_POWER_VOLTS {
                    3.0
                } else {
                    0.0
                }
            }
            LogVar::SupervisorInfo => f64::from(self.info()),
        }
    }

    /// `logRunBlock`: each started block's values, read and converted to their fetch
    /// types, with the time since boot in ms (3 bytes).
    fn log_data(&mut self, out: &mut Vec<Packet>) {
        let now = self.now;
        let due: Vec<u8> = self
            .blocks
            .iter()
            .filter(|(_, b)| b.next.is_some_and(|n| n <= now + 1e-9))
            .map(|(id, _)| *id)
            .collect();
        for id in due {
            let vars = self.blocks[&id].vars.clone();
            let mut values = Vec::with_capacity(log::MAX_BLOCK_BYTES);
            for (ty, var) in vars {
                values.extend(ty.encode(self.log_value(LOG_TOC[usize::from(var)].3)));
            }
            let ms = (now * 1000.0).round() as u32 & 0x00FF_FFFF;
            out.push(log::data(id, ms, &values));
            if let Some(b) = self.blocks.get_mut(&id) {
                let mut next = b.next.unwrap_or(now) + b.period;
                if next <= now {
                    next = now + b.period;
                }
                b.next = Some(next);
            }
        }
    }

    /// `param_logic.c`: the TOC (v2), reads, writes, set-by-name, the extended type.
    fn param_packet(&mut self, p: &Packet, out: &mut Vec<Packet>) {
        if p.channel == toc::CHANNEL {
            match toc::decode_request(Subsystem::Param, p) {
                Ok(toc::Request::Info) => out.push(toc::info_answer(
                    Subsystem::Param,
                    &toc::Info {
                        count: PARAM_TOC.len() as u16,
                        crc: param_toc_crc(),
                        limits: None,
                    },
                )),
                Ok(toc::Request::Item(id)) => out.push(match PARAM_TOC.get(usize::from(id)) {
                    Some((g, n, ty, _, _)) => toc::item_answer(
                        Subsystem::Param,
                        &toc::Item {
                            id,
                            type_byte: *ty,
                            group: (*g).into(),
                            name: (*n).into(),
                        },
                    ),
                    None => Packet::new(Port::Param, toc::CHANNEL, vec![toc::ITEM_V2]),
                }),
                Err(_) => {}
            }
            return;
        }
        let Ok(req) = param::decode_request(p) else {
            return;
        };
        let ty = |id: u16| {
            PARAM_TOC
                .get(usize::from(id))
                .and_then(|e| VarType::from_code(e.2, Subsystem::Param).map(|t| (t, e.2)))
        };
        match req {
            ParamRequest::Read(id) => out.push(match ty(id) {
                Some((t, _)) => param::read_answer(id, &t.encode(self.params[usize::from(id)])),
                None => param::refusal(param::READ, id, ENOENT),
            }),
            ParamRequest::Write(id, value) => match ty(id) {
                None => out.push(param::refusal(param::WRITE, id, ENOENT)),
                // read only: no answer at all (paramWriteProcess)
                Some((_, byte)) if byte & PARAM_READ_ONLY != 0 => {}
                Some((t, _)) => {
                    if let Some(x) = t.decode(&value) {
                        self.write_param(usize::from(id), x);
                    }
                    // the firmware echoes the request: cflib stores it as the new value
                    out.push(param::write_answer(id, &value));
                }
            },
            ParamRequest::SetByName {
                name,
                type_byte,
                value,
            } => {
                let found = PARAM_TOC
                    .iter()
                    .position(|(g, n, ..)| format!("{g}.{n}") == name);
                let errno = match found {
                    None => ENOENT,
                    Some(i) => {
                        let byte = PARAM_TOC[i].2;
                        if byte & PARAM_READ_ONLY != 0 {
                            EACCES
                        } else if type_byte
                            != byte & !(PARAM_CORE | PARAM_READ_ONLY | PARAM_EXTENDED)
                        {
                            EINVAL
                        } else {
                            match VarType::from_code(byte, Subsystem::Param)
                                .and_then(|t| t.decode(&value))
                            {
                                Some(x) => {
                                    self.write_param(i, x);
                                    0
                                }
                                None => EINVAL,
                            }
                        }
                    }
                };
                out.push(param::set_by_name_answer(&name, errno));
            }
            ParamRequest::ExtendedType(id) => out.push(match PARAM_TOC.get(usize::from(id)) {
                // persistent parameters are the extended ones (PARAM_PERSISTENT, bit 1)
                Some(e) if e.2 & PARAM_EXTENDED != 0 => param::extended_type_answer(id, 1),
                _ => param::extended_type_refusal(id, ENOENT),
            }),
        }
    }

    fn write_param(&mut self, i: usize, x: f64) {
        self.params[i] = x;
        if PARAM_TOC[i].4 == ParamVar::Stop && x != 0.0 {
            self.emergency_stop("stabilizer.stop");
        }
    }

    /// One step at time `t` with the true `state` and the rotors' thrust as a multiple of
    /// the weight; log data into `out`. Returns what the motors do.
    pub fn update(&mut self, t: f64, state: &State, thrust: f64, out: &mut Vec<Packet>) -> Control {
        let dt = (t - self.now).max(0.0);
        self.now = t;
        self.est = estimate(state, &self.origin);
        self.battery.draw(dt, thrust);
        // the emergency-stop watchdog, once armed by its first packet
        if self
            .estop_watchdog
            .is_some_and(|at| t - at > ESTOP_WATCHDOG)
        {
            self.estop_watchdog = None;
            self.emergency_stop("the emergency-stop watchdog (no renewal within 1 s)");
        }
        while t + 1e-9 >= self.hl_next {
            self.hl_next += HL_PERIOD;
            self.high_level_tick();
        }
        self.supervise();
        self.log_data(out);
        let control = self.control();
        if control != Control::Off {
            self.motors_at = Some(t);
        }
        control
    }

    /// `crtpCommanderHighLevelGetSetpoint` at 100 Hz, only while the vehicle may fly (a
    /// running plan is stopped otherwise, `crtpCommanderBlock`): idle, the null setpoint
    /// (motors off) and `pos`, `vel`, `yaw` := the estimate; flying or landing, the
    /// trajectory's point (landing ends idle).
    fn high_level_tick(&mut self) {
        if !self.state.can_fly() {
            self.stop_planner();
            self.hl = Eval {
                p: self.est.p,
                v: self.est.v,
                a: Vector3::zeros(),
                yaw: self.est.yaw,
                yaw_rate: 0.0,
            };
            return;
        }
        if self.planner == PlannerState::Landing
            && self.traj.as_ref().is_some_and(|tr| tr.finished(self.now))
        {
            self.stop_planner();
            self.log
                .push("landed: the high-level commander stops the motors".into());
        }
        match (&self.traj, self.planner) {
            (Some(tr), PlannerState::Flying | PlannerState::Landing) => {
                let e = tr.eval(self.now);
                self.hl = e;
                let mut sp = Setpoint::full(e.p, e.v, e.a);
                sp.yaw = e.yaw;
                sp.yaw_rate = e.yaw_rate;
                self.set_setpoint(Commanded::Track(sp), PRIORITY_HIGHLEVEL);
            }
            _ => {
                self.hl = Eval {
                    p: self.est.p,
                    v: self.est.v,
                    a: Vector3::zeros(),
                    yaw: self.est.yaw,
                    yaw_rate: 0.0,
                };
                self.set_setpoint(Commanded::Null, PRIORITY_HIGHLEVEL);
            }
        }
    }

    /// `supervisor.c`'s state machine, as far as a simulation shows it: flying when the
    /// motors ran within 2 s; the commander watchdog while flying (the setpoint older
    /// than 500 ms levels out, older than 2 s locks); landed, then reset after 3 s.
    fn supervise(&mut self) {
        let t = self.now;
        let flying = self.motors_at.is_some_and(|m| t - m < FLYING_HYSTERESIS);
        let age = t - self.slot.at;
        use SupervisorState as S;
        match self.state {
            S::PreFlChecksPassed => {
                if !self.opts.require_arming {
                    self.armed = true;
                    self.state = S::ReadyToFly;
                }
            }
            S::ReadyToFly => {
                if flying {
                    self.state = S::Flying;
                }
            }
            S::Flying | S::WarningLevelOut => {
                if age > WATCHDOG_SHUTDOWN {
                    self.state = S::Locked;
                    self.stop_planner();
                    self.log.push(
                        "commander watchdog: no setpoint for 2 s, motors off, locked until restarted"
                            .into(),
                    );
                } else if !flying {
                    self.state = S::Landed;
                    self.landed_at = t;
                } else if age > WATCHDOG_LEVEL {
                    if self.state == S::Flying {
                        self.log.push(
                            "commander watchdog: no setpoint for 500 ms, levelling out".into(),
                        );
                    }
                    self.state = S::WarningLevelOut;
                } else {
                    self.state = S::Flying;
                }
            }
            S::Landed => {
                if flying {
                    self.state = S::Flying;
                } else if t - self.landed_at > LANDED_TIMEOUT {
                    // Reset: disarmed; an auto-arming build arms itself again
                    if self.opts.require_arming {
                        self.armed = false;
                        self.state = S::PreFlChecksPassed;
                    } else {
                        self.state = S::ReadyToFly;
                    }
                }
            }
            S::Locked => {}
        }
    }

    /// What the stabilizer flies: nothing unless the supervisor lets it
    /// (`supervisorAreMotorsAllowedToRun`); the slot's setpoint, levelled out in
    /// WarningLevelOut (`supervisorOverrideSetpoint`: x and y modes off, roll and pitch
    /// 0, yaw rate 0, the height kept).
    fn control(&self) -> Control {
        if !self.state.can_fly() || !self.armed {
            return Control::Off;
        }
        let o = self.origin;
        match self.slot.sp {
            Commanded::Null => Control::Off,
            Commanded::Track(sp) => {
                let mut w = sp;
                if self.state == SupervisorState::WarningLevelOut {
                    w = Setpoint {
                        p: [None, None, sp.p[2]],
                        v: [None, None, sp.v[2]],
                        a: Vector3::zeros(),
                        yaw: self.est.yaw,
                        yaw_rate: 0.0,
                    };
                }
                for r in 0..3 {
                    w.p[r] = w.p[r].map(|x| x + o[r]);
                }
                Control::Fly(w)
            }
            Commanded::Rpyt {
                roll,
                pitch,
                yaw_rate,
                thrust,
            } => {
                // the attitude setpoint as the acceleration it gives: thrust as a fraction
                // of the rotors' most (65535), tilted by roll and pitch at the current yaw
                let f = f64::from(thrust) / 65535.0 * RPYT_MAX_THRUST_TO_WEIGHT * vehicle::G;
                let level = self.state == SupervisorState::WarningLevelOut;
                let (roll, pitch, yaw_rate) = if level {
                    (0.0, 0.0, 0.0)
                } else {
                    (roll, pitch, yaw_rate)
                };
                let (r, p, y) = (roll.to_radians(), pitch.to_radians(), self.est.yaw);
                let b3 = Vector3::new(
                    y.cos() * p.sin() * r.cos() + y.sin() * r.sin(),
                    y.sin() * p.sin() * r.cos() - y.cos() * r.sin(),
                    p.cos() * r.cos(),
                );
                let a = b3 * f - Vector3::new(0.0, 0.0, vehicle::G);
                Control::Fly(Setpoint {
                    p: [None; 3],
                    v: [None; 3],
                    a,
                    yaw: wrap_pi(self.est.yaw),
                    yaw_rate: yaw_rate.to_radians(),
                })
            }
        }
    }
}

/// A Crazyflie 2.1's thrust at full RPYT thrust as a multiple of its weight: about 2
/// (Bitcraze: some 60 g of thrust for a 27 g take-off weight... with its battery and
/// deck, about twice the weight).
const RPYT_MAX_THRUST_TO_WEIGHT: f64 = 2.0;

fn estimate(s: &State, origin: &Vector3<f64>) -> Estimate {
    Estimate {
        p: s.p - origin,
        v: s.v,
        yaw: yaw_enu(&s.q),
    }
}

/// The TOC's checksum: crc32 over the entries' type, group and name, as `log.c` and
/// `param_logic.c` chain theirs, so that a client caching TOCs by it (cflib's `rw_cache`)
/// sees a new one whenever the TOC changes.
fn crc32(parts: impl Iterator<Item = Vec<u8>>) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for bytes in parts {
        for b in bytes {
            crc ^= u32::from(b);
            for _ in 0..8 {
                let mask = (crc & 1).wrapping_neg();
                crc = (crc >> 1) ^ (0xEDB8_8320 & mask);
            }
        }
    }
    !crc
}

fn log_toc_crc() -> u32 {
    crc32(
        LOG_TOC.iter().map(|(g, n, t, _)| {
            [&[t.code(Subsystem::Log)][..], g.as_bytes(), n.as_bytes()].concat()
        }),
    )
}

fn param_toc_crc() -> u32 {
    crc32(
        PARAM_TOC
            .iter()
            .map(|(g, n, t, ..)| [&[*t][..], g.as_bytes(), n.as_bytes()].concat()),
    )
}
