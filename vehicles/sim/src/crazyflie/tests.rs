//! The firmware against a scripted ground: packets in, packets out, flown in simulated
//! time (1 ms a step), no sockets, no clocks. The connection's bytes are those cflib 0.1.34
//! exchanged with the firmware-like fake vehicle of `/work/notes/cflib_vectors.py`.

use crtp::commander::{self, FullState};
use crtp::high_level::{self, Command as Hl};
use crtp::log::{self, Control as LogControl};
use crtp::supervisor;
use crtp::toc::VarType;
use crtp::Packet;
use nalgebra::Vector3;
use topology::{Feedback, VehicleSpec};

use super::firmware::{BatteryOptions, Options, HL_PERIOD};
use super::*;

fn physics() -> Physics {
    Physics::new(&VehicleSpec {
        params_name: "crazyflie".into(),
        params: vehicle::Params::crazyflie(),
        overridden: Vec::new(),
        feedback: Feedback::Reference,
        altitude: Some(1.0),
        substeps: 1,
        takeoff_speed: Some(0.5),
    })
    .unwrap()
}

/// The origin of the vehicle's estimate in the world, and where it stands.
const ORIGIN: [f64; 3] = [0.5, -1.0, 0.0];
const START: [f64; 2] = [1.0, 2.0];

/// A vehicle flown in simulated time, packets sent in between.
struct Flight {
    v: SimCrazyflie,
    physics: Physics,
    k: u64,
    /// everything the vehicle sent while stepping (log data)
    sent: Vec<Packet>,
}

impl Flight {
    fn new() -> Self {
        Self::with(Options::default())
    }

    fn with(opts: Options) -> Self {
        Self {
            v: SimCrazyflie::new(1, START, Vector3::from(ORIGIN), opts),
            physics: physics(),
            k: 0,
            sent: Vec::new(),
        }
    }

    fn t(&self) -> f64 {
        self.k as f64 * PHYSICS_DT
    }

    /// Steps to `until`, calling `each` first at every step (it may send).
    fn fly_to(&mut self, until: f64, mut each: impl FnMut(f64, &mut SimCrazyflie)) {
        while self.t() < until - 1e-9 {
            let t = self.t();
            each(t, &mut self.v);
            assert!(
                self.v.step(t, &self.physics, &mut self.sent),
                "diverged at {t}"
            );
            self.k += 1;
        }
    }

    fn wait(&mut self, until: f64) {
        self.fly_to(until, |_, _| {});
    }

    fn send(&mut self, p: &Packet) -> Vec<Packet> {
        let mut out = Vec::new();
        self.v.receive(self.t(), p, &mut out);
        out
    }

    fn raw(&mut self, bytes: &[u8]) -> Vec<Vec<u8>> {
        let p = Packet::from_bytes(bytes).unwrap();
        self.send(&p).iter().map(|a| a.to_bytes()).collect()
    }

    /// The estimate, own frame.
    fn own(&self) -> Vector3<f64> {
        self.v.state.p - Vector3::from(ORIGIN)
    }

    fn hl(&mut self, c: Hl) -> u8 {
        let out = self.send(&high_level::encode(&c));
        assert_eq!(out.len(), 1, "{out:?}");
        out[0].data[3]
    }
}

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

/// An answer's bytes with the header's bits 2 and 3 cleared (the firmware's own headers,
/// which the vectors show; cflib ignores those bits).
fn fw(mut b: Vec<u8>) -> Vec<u8> {
    b[0] &= 0xF3;
    b
}

fn takeoff(height: f32, duration: f32) -> Hl {
    Hl::Takeoff {
        group: 0,
        height,
        yaw: 0.0,
        use_current_yaw: false,
        duration,
    }
}

fn land(duration: f32) -> Hl {
    Hl::Land {
        group: 0,
        height: 0.0,
        yaw: 0.0,
        use_current_yaw: false,
        duration,
    }
}

fn full_state(p: [f64; 3]) -> Packet {
    commander::full_state(&FullState {
        p,
        v: [0.0; 3],
        a: [0.0; 3],
        q: [0.0, 0.0, 0.0, 1.0],
        rates: [0.0; 3],
    })
    .unwrap()
}

#[test]
fn cflibs_connection_sequence_gets_the_firmwares_answers() {
    let mut f = Flight::new();
    f.wait(0.2);
    let ask = |f: &mut Flight, req: &str| -> Vec<u8> {
        let out = f.raw(&hex(req));
        assert_eq!(out.len(), 1, "{req}: {out:?}");
        fw(out[0].clone())
    };
    let mut source = hex("f1");
    source.extend_from_slice(b"Bitcraze Crazyflie");
    source.resize(31, 0);
    assert_eq!(ask(&mut f, "fd 00"), source);
    assert_eq!(ask(&mut f, "dd 00"), hex("d1 00 0c 00 00 00"));
    assert_eq!(ask(&mut f, "5d 05"), hex("51 05 00 00"));
    let info = ask(&mut f, "5c 03");
    assert_eq!(info.len(), 10);
    assert_eq!(
        (info[1], &info[2..4], info[8], info[9]),
        (3, &[10u8, 0][..], 16, 128)
    );
    // the first eight log entries are the vectors' byte for byte
    let vectors = [
        "50 02 00 00 07 73 74 61 74 65 45 73 74 69 6d 61 74 65 00 78 00",
        "50 02 05 00 07 73 74 61 74 65 45 73 74 69 6d 61 74 65 00 76 7a 00",
        "50 02 06 00 07 70 6d 00 76 62 61 74 00",
        "50 02 07 00 02 73 75 70 65 72 76 69 73 6f 72 00 69 6e 66 6f 00",
    ];
    for (id, v) in [0u8, 5, 6, 7].iter().zip(vectors) {
        assert_eq!(ask(&mut f, &format!("5c 02 {id:02x} 00")), hex(v));
    }
    for id in 0..10u8 {
        let item = ask(&mut f, &format!("5c 02 {id:02x} 00"));
        // a type cflib knows (1..8, no flags) and a NUL-terminated name
        assert!(
            (1..=8).contains(&item[4]) && item.last() == Some(&0),
            "{item:?}"
        );
    }
    assert_eq!(ask(&mut f, "4c 01"), hex("40 01 00"));
    let pinfo = ask(&mut f, "2c 03");
    assert_eq!((pinfo.len(), pinfo[1], pinfo[2]), (8, 3, 7));
    assert_eq!(
        ask(&mut f, "2c 02 00 00"),
        hex("20 02 00 00 28 63 6f 6d 6d 61 6e 64 65 72 00 65 6e 48 69 67 68 4c 65 76 65 6c 00")
    );
    assert_eq!(
        ask(&mut f, "2c 02 05 00"),
        hex("20 02 05 00 19 73 75 70 65 72 76 69 73 6f 72 00 70 72 65 66 6c 74 54 69 6d 65 6f 75 74 00")
    );
    // the extended (persistent) one's type, then every value at its type's size
    assert_eq!(ask(&mut f, "2f 07 05 00"), hex("23 07 05 00 00 01"));
    assert_eq!(ask(&mut f, "2d 00 00"), hex("21 00 00 00 00"));
    assert_eq!(ask(&mut f, "2d 02 00"), hex("21 02 00 00 00 00 00 3f"));
    assert_eq!(ask(&mut f, "2d 05 00"), hex("21 05 00 00 30 75"));
    assert_eq!(ask(&mut f, "2d 06 00").len(), 8);
    assert_eq!(
        ask(&mut f, "2d 63 00"),
        hex("21 63 00 02"),
        "no such parameter"
    );
    // the latency ping comes back unchanged
    let ping = hex("fc 00 01 02 03 04 05 06 07 08");
    assert_eq!(f.raw(&ping), vec![ping.clone()]);
    // the platform's texts, and nothing for null packets and the sink
    assert_eq!(ask(&mut f, "dd 02")[2..], *b"CF21");
    assert!(f.raw(&hex("f3")).is_empty() && f.raw(&hex("fe 01")).is_empty());
    // supervisor: armed by itself, may fly; its state query
    assert_eq!(ask(&mut f, "9d 01 01"), hex("91 81 01 01"));
    let state = f.send(&supervisor::state_request());
    let bits = supervisor::decode_state_answer(&state[0]).unwrap();
    assert_eq!(bits & 0x00F, 0x00E, "armed, auto-arm, can fly: {bits:#x}");
}

#[test]
fn log_blocks_answer_errnos_and_send_the_estimate_at_their_period() {
    let mut f = Flight::new();
    let state = LogControl::Create {
        block: 1,
        vars: (0..6).map(|id| (VarType::F32, id)).collect(),
    };
    let answer = |f: &mut Flight, c: &LogControl| {
        let out = f.send(&log::encode(c).unwrap());
        log::decode_answer(&out[0]).unwrap()
    };
    assert_eq!(answer(&mut f, &state), (6, 1, 0));
    assert_eq!(answer(&mut f, &state), (6, 1, 17), "EEXIST");
    let bat = LogControl::Create {
        block: 2,
        vars: vec![(VarType::F32, 6), (VarType::U16, 7)],
    };
    assert_eq!(answer(&mut f, &bat), (6, 2, 0));
    let too_big = LogControl::Append {
        block: 1,
        vars: vec![(VarType::F32, 6)],
    };
    assert_eq!(answer(&mut f, &too_big), (7, 1, 7), "E2BIG: 28 value bytes");
    let unknown = LogControl::Create {
        block: 3,
        vars: vec![(VarType::F32, 99)],
    };
    assert_eq!(answer(&mut f, &unknown), (6, 3, 2), "ENOENT");
    assert_eq!(
        answer(
            &mut f,
            &LogControl::Start {
                block: 9,
                period_10ms: 10
            }
        ),
        (3, 9, 2)
    );
    // the v1 create is gone from current firmware
    assert_eq!(f.raw(&hex("5d 00 04 07 00 00")), vec![hex("5d 00 04 08")]);
    assert_eq!(
        answer(
            &mut f,
            &LogControl::Start {
                block: 1,
                period_10ms: 10
            }
        ),
        (3, 1, 0)
    );
    assert_eq!(
        answer(
            &mut f,
            &LogControl::Start {
                block: 2,
                period_10ms: 50
            }
        ),
        (3, 2, 0)
    );
    f.wait(1.05);
    let data: Vec<(u8, u32, Vec<u8>)> = f
        .sent
        .iter()
        .map(|p| {
            let (b, ts, v) = log::decode_data(p).unwrap();
            (b, ts, v.to_vec())
        })
        .collect();
    let state_blocks: Vec<_> = data.iter().filter(|d| d.0 == 1).collect();
    assert_eq!(state_blocks.len(), 10, "every 100 ms for a second");
    assert_eq!(state_blocks[0].1, 100);
    assert_eq!(state_blocks[9].1 - state_blocks[8].1, 100);
    // its estimate: the world less the origin, on the ground
    let x: Vec<f64> = (0..6)
        .map(|i| VarType::F32.decode(&state_blocks[9].2[4 * i..]).unwrap())
        .collect();
    assert!(
        (x[0] - 0.5).abs() < 1e-6 && (x[1] - 3.0).abs() < 1e-6 && x[2] == 0.0,
        "{x:?}"
    );
    let bats: Vec<_> = data.iter().filter(|d| d.0 == 2).collect();
    assert_eq!(bats.len(), 2);
    let vbat = VarType::F32.decode(&bats[1].2).unwrap();
    assert!((3.9..4.2).contains(&vbat), "{vbat}");
    let info = VarType::U16.decode(&bats[1].2[4..]).unwrap() as u16;
    assert_eq!(info & 0x008, 0x008, "can fly");
    assert_eq!(answer(&mut f, &LogControl::Stop(1)), (4, 1, 0));
    f.sent.clear();
    f.wait(1.6);
    assert!(f.sent.iter().all(|p| p.data[0] == 2), "block 1 stopped");
    assert_eq!(answer(&mut f, &LogControl::Delete(1)), (2, 1, 0));
    assert_eq!(answer(&mut f, &LogControl::Delete(1)), (2, 1, 2));
    assert_eq!(answer(&mut f, &LogControl::Reset), (5, 0, 0));
    f.sent.clear();
    f.wait(2.5);
    assert!(f.sent.is_empty(), "every block gone");
}

#[test]
fn the_high_level_commander_takes_off_hovers_goes_to_and_lands() {
    let mut f = Flight::new();
    f.wait(0.5);
    assert_eq!(f.v.control, Control::Off);
    assert_eq!(f.hl(takeoff(0.5, 2.0)), 0);
    assert_eq!(f.hl(takeoff(0.5, 2.0)), 1, "only from idle");
    f.wait(1.5);
    let mid = f.own().z;
    // half way through the polynomial: half way up (less the controller's lag)
    assert!(
        mid > 0.2 && mid < 0.26,
        "climbing along the polynomial: {mid}"
    );
    f.wait(3.5);
    let p = f.own();
    assert!((p - Vector3::new(0.5, 3.0, 0.5)).norm() < 0.02, "{p:?}");
    assert_eq!(f.v.firmware.supervisor(), SupervisorState::Flying);
    let go = Hl::GoTo {
        group: 0,
        relative: true,
        linear: false,
        p: [0.3, 0.0, 0.0],
        yaw: 0.0,
        duration: 1.5,
    };
    assert_eq!(f.hl(go), 0);
    f.wait(6.0);
    assert!(
        (f.own() - Vector3::new(0.8, 3.0, 0.5)).norm() < 0.02,
        "{:?}",
        f.own()
    );
    // a command for another group does nothing
    assert_eq!(f.hl(Hl::SetGroupMask(1)), 0);
    assert_eq!(f.hl(Hl::Stop { group: 2 }), 0);
    assert_eq!(f.v.firmware.planner(), PlannerState::Flying);
    assert_eq!(f.hl(land(2.0)), 0);
    assert_eq!(f.hl(land(2.0)), 1, "landing already");
    f.wait(8.5);
    assert_eq!(f.v.firmware.planner(), PlannerState::Idle);
    assert_eq!(f.v.control, Control::Off);
    assert!(f.v.state.p.z < 0.005, "{:?}", f.v.state.p);
    // the flying hysteresis' 2 s, then landed; 3 s later reset and ready again
    f.wait(11.0);
    assert_eq!(f.v.firmware.supervisor(), SupervisorState::Landed);
    f.wait(14.0);
    assert_eq!(f.v.firmware.supervisor(), SupervisorState::ReadyToFly);
    assert_eq!(f.hl(Hl::Other(11)), 8, "a spiral is not simulated: ENOEXEC");
}

#[test]
fn a_streamed_setpoint_takes_over_and_notify_setpoint_stop_hands_back() {
    let mut f = Flight::new();
    f.hl(takeoff(0.5, 1.5));
    f.wait(3.0);
    // streamed at 50 Hz: the planner stops, the stream is flown
    let sp = full_state([0.8, 3.0, 0.5]);
    f.fly_to(5.0, |t, v| {
        if ((t * 1000.0).round() as u64).is_multiple_of(20) {
            v.receive(t, &sp, &mut Vec::new());
        }
    });
    assert_eq!(f.v.firmware.planner(), PlannerState::Idle);
    assert!(
        (f.own() - Vector3::new(0.8, 3.0, 0.5)).norm() < 0.02,
        "{:?}",
        f.own()
    );
    // the high-level commander cannot take it back while the stream has the priority
    assert_eq!(f.hl(takeoff(1.0, 1.0)), 0);
    f.fly_to(5.5, |t, v| {
        if ((t * 1000.0).round() as u64).is_multiple_of(20) {
            v.receive(t, &sp, &mut Vec::new());
        }
    });
    assert_eq!(
        f.v.firmware.planner(),
        PlannerState::Idle,
        "stopped again by the stream"
    );
    assert!((f.own().z - 0.5).abs() < 0.02);
    // notify_setpoint_stop, then a go-to at once: the planner flies from where it is
    f.send(&commander::notify_setpoint_stop(0));
    let go = Hl::GoTo {
        group: 0,
        relative: false,
        linear: false,
        p: [0.8, 3.0, 0.8],
        yaw: 0.0,
        duration: 1.0,
    };
    assert_eq!(f.hl(go), 0);
    f.wait(7.5);
    assert!(
        (f.own() - Vector3::new(0.8, 3.0, 0.8)).norm() < 0.02,
        "{:?}",
        f.own()
    );
    assert_eq!(
        f.v.firmware.supervisor(),
        SupervisorState::Flying,
        "HL never trips the watchdog"
    );
    // notify alone: the idle planner's null setpoint stops the motors
    let sp2 = full_state([0.8, 3.0, 0.8]);
    f.send(&sp2);
    f.send(&commander::notify_setpoint_stop(100));
    f.wait(7.5 + 2.0 * HL_PERIOD);
    assert_eq!(f.v.control, Control::Off);
}

#[test]
fn the_watchdog_levels_out_at_half_a_second_and_locks_at_two() {
    let mut f = Flight::new();
    let sp = full_state([0.5, 3.0, 0.6]);
    let mut last = 0.0;
    f.fly_to(4.0, |t, v| {
        if ((t * 1000.0).round() as u64).is_multiple_of(20) {
            v.receive(t, &sp, &mut Vec::new());
            last = t;
        }
    });
    assert!(
        (f.own() - Vector3::new(0.5, 3.0, 0.6)).norm() < 0.02,
        "{:?}",
        f.own()
    );
    f.wait(last + 0.45);
    assert_eq!(f.v.firmware.supervisor(), SupervisorState::Flying);
    f.wait(last + 0.55);
    assert_eq!(f.v.firmware.supervisor(), SupervisorState::WarningLevelOut);
    match f.v.control {
        Control::Fly(s) => {
            assert_eq!((s.p[0], s.p[1]), (None, None), "x and y let go");
            assert_eq!(s.p[2], Some(0.6), "the height kept (world = own here)");
        }
        Control::Off => panic!("levelling, not off"),
    }
    f.wait(last + 1.9);
    assert!(
        (f.own().z - 0.6).abs() < 0.05,
        "held its height: {:?}",
        f.own()
    );
    assert!(f.v.state.tilt_deg() < 2.0);
    f.wait(last + 2.05);
    assert_eq!(f.v.firmware.supervisor(), SupervisorState::Locked);
    assert_eq!(f.v.control, Control::Off);
    // locked: the stream and the high-level commander are refused until restarted
    f.send(&sp);
    assert_eq!(f.hl(takeoff(0.5, 1.0)), 16, "EBUSY");
    f.wait(last + 3.0);
    assert_eq!(f.v.control, Control::Off);
    assert!(f.v.state.p.z < 0.01, "fell: {:?}", f.v.state.p);
    let info = f.v.firmware.info();
    assert_eq!(info & 0x048, 0x040, "locked, cannot fly: {info:#x}");
}

#[test]
fn the_emergency_stop_and_its_legacy_forms_cut_the_motors_for_good() {
    for (how, bytes) in [
        ("supervisor", "9d 03"),
        ("localization", "6d 03"),
        ("param", "2e 04 00 01"),
    ] {
        let mut f = Flight::new();
        f.hl(takeoff(0.5, 1.0));
        f.wait(2.0);
        assert!(f.own().z > 0.45, "{how}");
        let out = f.raw(&hex(bytes));
        assert!(out.len() <= 1, "{how}: no answer but the param echo");
        f.wait(2.0 + PHYSICS_DT * 2.0);
        assert_eq!(f.v.firmware.supervisor(), SupervisorState::Locked, "{how}");
        assert_eq!(f.v.control, Control::Off, "{how}");
        f.wait(3.0);
        assert!(f.v.state.p.z < 0.01, "{how}: fell");
        assert_eq!(f.hl(takeoff(0.5, 1.0)), 16, "{how}: EBUSY");
    }
    // the e-stop watchdog: off until its first packet, then it must be renewed in 1 s
    let mut f = Flight::new();
    f.wait(2.0);
    f.raw(&hex("9d 04"));
    f.wait(2.9);
    f.raw(&hex("9d 04"));
    f.wait(3.8);
    assert_eq!(f.v.firmware.supervisor(), SupervisorState::ReadyToFly);
    f.wait(4.0);
    assert_eq!(f.v.firmware.supervisor(), SupervisorState::Locked);
}

#[test]
fn params_write_read_back_and_refuse_as_the_firmware_does() {
    let mut f = Flight::new();
    // hlCommander.vtoff = 0.25: echoed, then read back
    assert_eq!(
        f.raw(&hex("2e 02 00 00 00 80 3e")),
        vec![hex("2e 02 00 00 00 80 3e")]
    );
    assert_eq!(
        fw(f.raw(&hex("2d 02 00")).remove(0)),
        hex("21 02 00 00 00 00 80 3e")
    );
    // read only: no answer at all; unknown: ENOENT
    assert!(f.raw(&hex("2e 06 00 01 00 00 00")).is_empty());
    assert_eq!(f.raw(&hex("2e 40 00 01")), vec![hex("2e 40 00 02")]);
    // set by name (cflib's set_value_raw), its answer with the errno
    let mut by_name = hex("2f 00");
    by_name.extend_from_slice(b"commander\0enHighLevel\0");
    by_name.extend_from_slice(&[0x08, 1]);
    let mut ok = by_name[..by_name.len() - 2].to_vec();
    ok.push(0);
    assert_eq!(f.raw(&by_name), vec![ok]);
    assert_eq!(f.raw(&hex("2d 00 00")).remove(0)[4], 1);
    let mut wrong_type = by_name.clone();
    let n = wrong_type.len();
    wrong_type[n - 2] = 0x09;
    assert_eq!(*f.raw(&wrong_type)[0].last().unwrap(), 22, "EINVAL");
    let mut ro = hex("2f 00");
    ro.extend_from_slice(b"firmware\0revision0\0");
    ro.extend_from_slice(&[0x0A, 1, 0, 0, 0]);
    assert_eq!(*f.raw(&ro)[0].last().unwrap(), 13, "EACCES");
    // not extended: ENOENT
    assert_eq!(f.raw(&hex("2f 07 00 00")), vec![hex("2f 07 00 00 02")]);
}

#[test]
fn the_battery_sags_under_thrust_and_drains_as_told() {
    let low = Options {
        battery: BatteryOptions {
            start_volts: 3.5,
            capacity_mah: 5.0,
        },
        require_arming: false,
    };
    let mut f = Flight::with(low);
    f.wait(0.5);
    let rest = f.v.firmware.vbat();
    assert!((rest - 3.5).abs() < 0.05, "{rest}");
    f.hl(takeoff(0.5, 1.0));
    f.wait(2.0);
    let hover = f.v.firmware.vbat();
    assert!(hover < rest - 0.2, "sags under load: {rest} -> {hover}");
    f.wait(6.0);
    // 5 mAh at some 2 A: a tenth of its charge in 4 s of hover
    assert!(
        f.v.firmware.vbat() < hover - 0.05,
        "drains: {hover} -> {}",
        f.v.firmware.vbat()
    );
    // a brushless-like build needs the arming request before it flies
    let mut b = Flight::with(Options {
        require_arming: true,
        ..Options::default()
    });
    b.wait(0.2);
    assert_eq!(b.hl(takeoff(0.5, 1.0)), 16, "EBUSY while not armed");
    assert_eq!(b.raw(&hex("9d 01 01")), vec![hex("9d 81 01 01")]);
    assert_eq!(b.hl(takeoff(0.5, 1.0)), 0);
    b.wait(2.0);
    assert!(b.own().z > 0.45);
}

#[test]
fn the_legacy_setpoint_is_locked_until_a_zero_thrust_and_zero_thrust_stops() {
    let mut f = Flight::new();
    let rpyt = |thrust: u16| {
        let mut b = hex("3c 00 00 00 00 00 00 00 00 00 00 00 00");
        b.extend_from_slice(&thrust.to_le_bytes());
        b
    };
    f.raw(&rpyt(50000));
    f.wait(0.1);
    assert_eq!(f.v.control, Control::Off, "thrust locked");
    f.raw(&rpyt(0));
    f.raw(&rpyt(50000));
    f.wait(0.2);
    assert!(matches!(f.v.control, Control::Fly(_)));
    // cflib's close_link: a zero legacy setpoint takes over from the planner and cuts thrust
    f.hl(takeoff(0.5, 1.0));
    f.raw(&rpyt(0));
    f.wait(0.3);
    assert_eq!(f.v.control, Control::Off);
    assert_eq!(f.v.firmware.planner(), PlannerState::Idle);
}
