//! The vehicle link over loopback UDP against scripted vehicles written with the mavlink
//! crate: the connection, the flight sequence through the plant's `Remote` (arming, the
//! take-off, the formation, the landing), a refused arm stopping the start with an error
//! that names the vehicle and the step, and a silent link making the vehicle hold.
//!
//! Every swarm here has its own UDP ports (each taken from the system by binding port 0),
//! and every wait is for a condition, with a deadline.

use std::net::UdpSocket;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mavlink::dialects::common::*;
use mavlink::{Connectable, ConnectionAddress, MavConnection, MavHeader, MavlinkVersion};
use nalgebra::Vector3;
use plant_sim::fleet::Remote;
use topology::Swarm;
use vehicle::{Setpoint, State};
use vehicle_plant::mavlink::setpoint::MASK_HOLD;
use vehicle_plant::{Fleet as MavFleet, FleetOptions};

/// A UDP port nobody uses now.
fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

const DT: f64 = 0.01;

/// A leader (ArduPilot) and one follower (PX4), each on its own port.
fn swarm(ports: [u16; 2]) -> Swarm {
    let text = format!(
        "name = \"mavlink-link-test-{pid}\"\nmode = \"realtime\"\nprotocol = \"adaptive\"\nmodel = \"quadrotor\"\ndim = 2\nepsilon = 0.1\ndt = {DT}\nduration = 1.0\n[faults]\ncommand_timeout = 5.0\n[vehicle]\naltitude = 1.0\ntakeoff_speed = 1.0\n[mavlink]\nsetpoint_rate = 50\nfence = {{ min = [-5.0, -5.0, 0.0], max = [5.0, 5.0, 2.5] }}\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\nvehicle = {{ mavlink = \"udpin:127.0.0.1:{p0}\", autopilot = \"ardupilot\" }}\n[followers]\ninput_bound = 2.0\n[[follower]]\nid = 1\np = [1.0, 0.0]\nvehicle = {{ mavlink = \"udpin:127.0.0.1:{p1}\", autopilot = \"px4\", origin = [1.0, 0.0, 0.0] }}\n[graph]\nedges = [\"0 -> 1\"]\n",
        pid = std::process::id(),
        p0 = ports[0],
        p1 = ports[1],
    );
    Swarm::parse(&text, Path::new("link-test.toml")).unwrap()
}

/// How the scripted vehicle behaves.
#[derive(Clone, Copy)]
struct Script {
    /// PX4 or ArduCopter
    ardupilot: bool,
    /// its system id
    system: u8,
    /// it answers an arm with MAV_RESULT_DENIED
    refuse_arm: bool,
}

/// What the scripted vehicle saw.
#[derive(Default)]
struct Seen {
    commands: Vec<COMMAND_LONG_DATA>,
    setpoints: Vec<SET_POSITION_TARGET_LOCAL_NED_DATA>,
    ground_heartbeats: Vec<(MavHeader, HEARTBEAT_DATA)>,
    armed: bool,
}

/// A scripted vehicle on its own thread: sends a heartbeat at 1 Hz (and a camera's,
/// which the ground must not take for the autopilot), its position, attitude and landed
/// state at 50 Hz (and a message the ground does not read), answers commands by
/// `Script`, flies the positions it is streamed exactly while armed in OFFBOARD/GUIDED,
/// climbs by itself on NAV_TAKEOFF and lands at 1 m/s on NAV_LAND, then disarms.
struct Fake {
    silent: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    seen: Arc<Mutex<Seen>>,
    thread: Option<JoinHandle<()>>,
}

impl Fake {
    fn start(port: u16, script: Script, ned: Vector3<f32>) -> Self {
        let silent = Arc::new(AtomicBool::new(false));
        let stop = Arc::new(AtomicBool::new(false));
        let seen = Arc::new(Mutex::new(Seen::default()));
        let (s, st, se) = (silent.clone(), stop.clone(), seen.clone());
        let thread = std::thread::spawn(move || fly(port, script, ned, &s, &st, &se));
        Self {
            silent,
            stop,
            seen,
            thread: Some(thread),
        }
    }

    fn seen<T>(&self, f: impl FnOnce(&Seen) -> T) -> T {
        f(&self.seen.lock().unwrap())
    }
}

impl Drop for Fake {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn fly(
    port: u16,
    script: Script,
    mut ned: Vector3<f32>,
    silent: &AtomicBool,
    stop: &AtomicBool,
    seen: &Mutex<Seen>,
) {
    let ConnectionAddress::Udp(udp) =
        ConnectionAddress::parse_address(&format!("udpout:127.0.0.1:{port}")).unwrap()
    else {
        unreachable!()
    };
    let mut conn = udp
        .read_timeout(Duration::from_millis(2))
        .connect::<MavMessage>()
        .unwrap();
    conn.set_protocol_version(MavlinkVersion::V2);
    let me = MavHeader {
        system_id: script.system as u32,
        component_id: 1,
        sequence: 0,
    };
    let camera = MavHeader {
        component_id: 100,
        ..me
    };
    let (guided, land_mode) = if script.ardupilot {
        (4, 9)
    } else {
        (6 << 16, 6 << 16 | 6 << 24)
    };
    let mut custom_mode: u32 = if script.ardupilot { 5 } else { 3 << 16 };
    let (mut armed, mut landing, mut climb_to) = (false, false, None::<f32>);
    let start = Instant::now();
    let (mut next_telemetry, mut next_heartbeat) = (start, start);
    let mut last = start;
    while !stop.load(Ordering::Relaxed) {
        let quiet = silent.load(Ordering::Relaxed);
        let send = |h: &MavHeader, m: &MavMessage| {
            if !quiet {
                let _ = conn.send(h, m);
            }
        };
        if let Ok((h, msg)) = conn.recv() {
            match msg {
                MavMessage::COMMAND_LONG(c) if c.target_system == script.system => {
                    seen.lock().unwrap().commands.push(c.clone());
                    let result = match c.command {
                        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM
                            if c.param1 == 1.0 && script.refuse_arm =>
                        {
                            MavResult::MAV_RESULT_DENIED
                        }
                        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                            armed = c.param1 == 1.0;
                            MavResult::MAV_RESULT_ACCEPTED
                        }
                        MavCmd::MAV_CMD_DO_SET_MODE => {
                            custom_mode = if script.ardupilot {
                                c.param2 as u32
                            } else {
                                (c.param2 as u32) << 16 | (c.param3 as u32) << 24
                            };
                            MavResult::MAV_RESULT_ACCEPTED
                        }
                        MavCmd::MAV_CMD_NAV_TAKEOFF if script.ardupilot && armed => {
                            climb_to = Some(c.param7);
                            MavResult::MAV_RESULT_ACCEPTED
                        }
                        MavCmd::MAV_CMD_NAV_LAND => {
                            // LAND ends a take-off under way
                            landing = true;
                            climb_to = None;
                            custom_mode = land_mode;
                            MavResult::MAV_RESULT_ACCEPTED
                        }
                        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => MavResult::MAV_RESULT_ACCEPTED,
                        _ => MavResult::MAV_RESULT_UNSUPPORTED,
                    };
                    send(
                        &me,
                        &MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                            command: c.command,
                            result,
                        }),
                    );
                }
                MavMessage::SET_POSITION_TARGET_LOCAL_NED(s)
                    if s.target_system == script.system =>
                {
                    seen.lock().unwrap().setpoints.push(s.clone());
                    if armed && custom_mode == guided && !landing {
                        climb_to = None;
                        let m = s.type_mask;
                        if !m.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE) {
                            ned.x = s.x;
                        }
                        if !m.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE) {
                            ned.y = s.y;
                        }
                        if !m.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE) {
                            ned.z = s.z;
                        }
                    }
                }
                MavMessage::HEARTBEAT(hb) => seen.lock().unwrap().ground_heartbeats.push((h, hb)),
                _ => {}
            }
        }
        let now = Instant::now();
        let dt = (now - last).as_secs_f32();
        last = now;
        if let Some(alt) = climb_to {
            ned.z = (ned.z - dt).max(-alt);
        }
        if landing {
            ned.z = (ned.z + dt).min(0.0);
            if ned.z == 0.0 {
                armed = false;
            }
        }
        seen.lock().unwrap().armed = armed;
        if now >= next_heartbeat {
            next_heartbeat += Duration::from_secs(1);
            let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
            if armed {
                base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            let autopilot = if script.ardupilot {
                MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
            } else {
                MavAutopilot::MAV_AUTOPILOT_PX4
            };
            // the camera's first: the ground must lock onto the autopilot, not it
            send(
                &camera,
                &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    custom_mode: 0,
                    mavtype: MavType::MAV_TYPE_CAMERA,
                    autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                    base_mode: MavModeFlag::empty(),
                    system_status: MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                }),
            );
            send(
                &me,
                &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    custom_mode,
                    mavtype: MavType::MAV_TYPE_QUADROTOR,
                    autopilot,
                    base_mode: base,
                    system_status: MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                }),
            );
        }
        if now >= next_telemetry {
            next_telemetry += Duration::from_millis(20);
            let ms = (now - start).as_millis() as u32;
            send(
                &me,
                &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: ms,
                    x: ned.x,
                    y: ned.y,
                    z: ned.z,
                    vx: 0.0,
                    vy: 0.0,
                    vz: 0.0,
                }),
            );
            send(
                &me,
                &MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                    time_boot_ms: ms,
                    q1: 1.0,
                    ..ATTITUDE_QUATERNION_DATA::DEFAULT
                }),
            );
            send(
                &me,
                &MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                    vtol_state: MavVtolState::MAV_VTOL_STATE_MC,
                    landed_state: if ned.z > -0.01 {
                        MavLandedState::MAV_LANDED_STATE_ON_GROUND
                    } else {
                        MavLandedState::MAV_LANDED_STATE_IN_AIR
                    },
                }),
            );
            send(
                &me,
                &MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
                    time_unix_usec: 0,
                    time_boot_ms: ms,
                }),
            );
        }
    }
}

fn options() -> FleetOptions {
    FleetOptions {
        connect_timeout: 10.0,
        stop: None,
        interrupts: None,
        print: true,
    }
}

/// Each agent's start: its `p` at the file's altitude.
const STARTS: [Vector3<f64>; 2] = [Vector3::new(0.0, 0.0, 1.0), Vector3::new(1.0, 0.0, 1.0)];

fn events(fleet: &MavFleet, agent: usize) -> Vec<String> {
    fleet.events()[agent]
        .iter()
        .map(|e| e.event.clone())
        .collect()
}

#[test]
fn two_vehicles_connect_arm_take_off_hold_on_a_silent_link_and_land() {
    let ports = [free_port(), free_port()];
    let swarm = swarm(ports);
    let ardupilot = Script {
        ardupilot: true,
        system: 1,
        refuse_arm: false,
    };
    let px4 = Script {
        ardupilot: false,
        system: 2,
        refuse_arm: false,
    };
    // both stand on the ground below their starts (agent 1's origin is at x = 1)
    let fakes = [
        Fake::start(ports[0], ardupilot, Vector3::zeros()),
        Fake::start(ports[1], px4, Vector3::zeros()),
    ];
    let mut fleet = MavFleet::open(&swarm, options()).unwrap();
    let mut states = vec![State::level(Vector3::zeros(), 0.0); 2];
    let mut setpoints =
        vec![Setpoint::full(Vector3::zeros(), Vector3::zeros(), Vector3::zeros()); 2];

    // the take-off, paced at dt by the fleet
    let deadline = Instant::now() + Duration::from_secs(40);
    let mut k = 0;
    while !fleet
        .take_off(k, &STARTS, &mut states, &mut setpoints)
        .unwrap()
    {
        assert!(
            Instant::now() < deadline,
            "no take-off: {:?}",
            fleet.events()
        );
        k += 1;
    }
    assert_eq!(
        events(&fleet, 0),
        [
            "connected",
            "streaming",
            "armed",
            "guided",
            "takeoff",
            "at_start"
        ]
    );
    assert_eq!(
        events(&fleet, 1),
        [
            "connected",
            "streaming",
            "armed",
            "offboard",
            "takeoff",
            "at_start"
        ]
    );
    // every event so far is before t = 0
    assert!(fleet.events().iter().flatten().all(|e| e.t <= 0.0));
    for (i, s) in states.iter().enumerate() {
        assert!((s.p - STARTS[i]).norm() < 0.05, "agent {i} at {}", s.p);
    }
    for (i, f) in fakes.iter().enumerate() {
        f.seen(|s| {
            // the ground's heartbeat, from the [mavlink] ids
            let (h, hb) = s.ground_heartbeats.first().expect("no ground heartbeat");
            assert_eq!((h.system_id, h.component_id), (255, 190));
            assert_eq!(hb.mavtype, MavType::MAV_TYPE_GCS);
            assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
            // the telemetry asked for at the setpoint rate
            let intervals: Vec<(f32, f32)> = s
                .commands
                .iter()
                .filter(|c| c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL)
                .map(|c| (c.param1, c.param2))
                .collect();
            assert_eq!(
                intervals[..3],
                [(32.0, 20_000.0), (31.0, 20_000.0), (245.0, 20_000.0)]
            );
            // addressed to the autopilot, not the camera
            assert!(s.commands.iter().all(|c| c.target_component == 1));
            // the first setpoints: a hold where it stands, in the local frame
            let first = s.setpoints.first().expect("no setpoints");
            assert_eq!(first.type_mask, MASK_HOLD);
            assert_eq!(first.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
            assert_eq!((first.x, first.y, first.z), (0.0, 0.0, 0.0), "agent {i}");
            assert!(s.armed, "agent {i} not armed");
        });
    }
    let takeoff = fakes[0].seen(|s| {
        s.commands
            .iter()
            .find(|c| c.command == MavCmd::MAV_CMD_NAV_TAKEOFF)
            .map(|c| c.param7)
    });
    assert_eq!(takeoff, Some(1.0));

    // the formation: the swarm's setpoints go out; then agent 1's link goes silent
    let sps: Vec<Setpoint> = STARTS
        .iter()
        .map(|p| Setpoint::full(*p, Vector3::zeros(), Vector3::zeros()))
        .collect();
    let mut t = 0.0;
    let mut tick = |fleet: &mut MavFleet, states: &mut [State]| {
        fleet.fly(t, &sps, &[false, false], states).unwrap();
        t += DT;
        std::thread::sleep(Duration::from_secs_f64(DT));
    };
    for _ in 0..20 {
        tick(&mut fleet, &mut states);
    }
    let quiet = Instant::now();
    fakes[1].silent.store(true, Ordering::Relaxed);
    let deadline = Instant::now() + Duration::from_secs(5);
    while !events(&fleet, 1).contains(&"link_silent".to_string()) {
        assert!(
            Instant::now() < deadline,
            "no link_silent: {:?}",
            fleet.events()[1]
        );
        tick(&mut fleet, &mut states);
    }
    // 0.5 s after the last message, which came up to a telemetry period (20 ms) before
    // the vehicle went quiet
    assert!(
        quiet.elapsed() >= Duration::from_millis(450),
        "{:?}",
        quiet.elapsed()
    );
    assert!(!events(&fleet, 0).contains(&"link_silent".to_string()));
    // the silent vehicle is sent a position-only hold where it was
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let last = fakes[1].seen(|s| s.setpoints.last().cloned()).unwrap();
        if last.type_mask == MASK_HOLD {
            // agent 1's origin is at x = 1: its start is its local (0, 0, -1)
            assert!(last.x.abs() < 0.05 && last.y.abs() < 0.05 && (last.z + 1.0).abs() < 0.05);
            break;
        }
        assert!(Instant::now() < deadline, "no hold sent");
        tick(&mut fleet, &mut states);
    }
    // heard again before command_timeout: it flies on, nothing landed
    fakes[1].silent.store(false, Ordering::Relaxed);
    let deadline = Instant::now() + Duration::from_secs(5);
    while !events(&fleet, 1).contains(&"link_back".to_string()) {
        assert!(
            Instant::now() < deadline,
            "no link_back: {:?}",
            fleet.events()[1]
        );
        tick(&mut fleet, &mut states);
    }
    assert!(fakes.iter().all(|f| f.seen(|s| s
        .commands
        .iter()
        .all(|c| c.command != MavCmd::MAV_CMD_NAV_LAND))));

    // the landing, paced at dt
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut k = 0;
    while !fleet.land(k, &mut states, &mut setpoints).unwrap() {
        assert!(
            Instant::now() < deadline,
            "no landing: {:?}",
            fleet.events()
        );
        k += 1;
    }
    for (i, fake) in fakes.iter().enumerate() {
        let e = events(&fleet, i);
        assert_eq!(
            e[e.len() - 3..],
            ["land", "landed", "disarmed"],
            "agent {i}: {e:?}"
        );
        assert!(!fake.seen(|s| s.armed));
    }
    for l in fleet.drivers() {
        assert!(l.setpoints_sent() > 50);
        assert_eq!(l.setpoints_refused(), 0);
    }
}

#[test]
fn a_refused_arm_stops_the_start_naming_the_vehicle_and_the_step_and_nothing_is_left_armed() {
    let ports = [free_port(), free_port()];
    let swarm = swarm(ports);
    let fakes = [
        Fake::start(
            ports[0],
            Script {
                ardupilot: true,
                system: 1,
                refuse_arm: false,
            },
            Vector3::zeros(),
        ),
        Fake::start(
            ports[1],
            Script {
                ardupilot: false,
                system: 2,
                refuse_arm: true,
            },
            Vector3::zeros(),
        ),
    ];
    let mut fleet = MavFleet::open(&swarm, options()).unwrap();
    let mut states = vec![State::level(Vector3::zeros(), 0.0); 2];
    let mut setpoints =
        vec![Setpoint::full(Vector3::zeros(), Vector3::zeros(), Vector3::zeros()); 2];
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut k = 0;
    let err = loop {
        match fleet.take_off(k, &STARTS, &mut states, &mut setpoints) {
            Err(e) => break e.to_string(),
            Ok(done) => assert!(!done, "took off although agent 1's arm is refused"),
        }
        assert!(Instant::now() < deadline, "no error: {:?}", fleet.events());
        k += 1;
    };
    let who = format!("agent 1 (px4, udpin:127.0.0.1:{}): arm: ", ports[1]);
    assert!(err.starts_with(&who), "{err}");
    assert!(err.contains("MAV_RESULT_DENIED"), "{err}");
    assert_eq!(events(&fleet, 1).last().map(String::as_str), Some("error"));
    // the fleet's end brings the other vehicle down: it may have armed, and be climbing,
    // or be arming (disarmed then), or, its heartbeat heard a tick later than the other's,
    // still stream before arming (left alone)
    fleet.finish(false);
    assert!(!fakes[0].seen(|s| s.armed), "agent 0 left armed");
    assert!(!fakes[1].seen(|s| s.armed));
    let last = events(&fleet, 0);
    let end = last.last().map(String::as_str);
    assert!(matches!(end, Some("disarmed" | "streaming")), "{last:?}");
    if last.contains(&"armed".to_string()) {
        assert_eq!(end, Some("disarmed"), "{last:?}");
    }
    // the vehicle that refused is not armed: it is sent nothing more
    assert_eq!(events(&fleet, 1).last().map(String::as_str), Some("error"));
    let arms = fakes[1].seen(|s| {
        s.commands
            .iter()
            .filter(|c| c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
            .count()
    });
    assert_eq!(arms, 1);
}

/// Bytes that are no MAVLink, a frame cut short, a frame with a wrong checksum, a frame
/// of a message the dialect lacks, an oversized datagram, and a ground station's
/// heartbeat (no autopilot to lock onto).
fn junk() -> Vec<Vec<u8>> {
    let mut frame = Vec::new();
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let header = MavHeader {
        system_id: 77,
        component_id: 1,
        sequence: 0,
    };
    mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, header, &hb).unwrap();
    let mut bad_crc = frame.clone();
    *bad_crc.last_mut().unwrap() ^= 0xFF;
    let mut unknown = frame.clone();
    unknown[7] = 0xEE;
    unknown[8] = 0xEE;
    vec![
        b"not mavlink at all".to_vec(),
        vec![0xFD; 300],
        frame[..frame.len() / 2].to_vec(),
        bad_crc,
        unknown,
        (0..60_000u32).map(|i| (i * 7919 % 251) as u8).collect(),
        frame,
    ]
}

#[test]
fn junk_on_the_port_before_the_vehicle_talks_changes_nothing() {
    // (not while it talks: on a `udpin:` port the answers go to the latest sender, so
    // a port is for its vehicle alone, docs/real-vehicles.md)
    let ports = [free_port(), free_port()];
    let swarm = swarm(ports);
    let mut fleet = MavFleet::open(&swarm, options()).unwrap();
    let blaster = UdpSocket::bind("127.0.0.1:0").unwrap();
    for d in junk() {
        for p in ports {
            blaster.send_to(&d, ("127.0.0.1", p)).unwrap();
        }
    }
    let mut states = vec![State::level(Vector3::zeros(), 0.0); 2];
    let mut setpoints =
        vec![Setpoint::full(Vector3::zeros(), Vector3::zeros(), Vector3::zeros()); 2];
    // a few ticks with nothing but junk: nobody is taken for the vehicle
    for k in 0..20 {
        assert!(!fleet
            .take_off(k, &STARTS, &mut states, &mut setpoints)
            .unwrap());
    }
    assert!(fleet.drivers().iter().all(|l| l.system_id().is_none()));
    assert!(fleet.events().iter().all(Vec::is_empty));
    let fakes = [
        Fake::start(
            ports[0],
            Script {
                ardupilot: true,
                system: 1,
                refuse_arm: false,
            },
            Vector3::zeros(),
        ),
        Fake::start(
            ports[1],
            Script {
                ardupilot: false,
                system: 2,
                refuse_arm: false,
            },
            Vector3::zeros(),
        ),
    ];
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut k = 20;
    while !(0..2).all(|i| events(&fleet, i).contains(&"armed".to_string())) {
        fleet
            .take_off(k, &STARTS, &mut states, &mut setpoints)
            .unwrap();
        assert!(Instant::now() < deadline, "not armed: {:?}", fleet.events());
        k += 1;
    }
    let locked: Vec<_> = fleet.drivers().iter().map(|l| l.system_id()).collect();
    assert_eq!(locked, [Some(1), Some(2)]);
    // brought down while the vehicles still talk (a fleet dropped after them would wait
    // for a disarm that no heartbeat can show)
    fleet.finish(false);
    assert!(fakes.iter().all(|f| !f.seen(|s| s.armed)));
}

#[test]
fn two_links_that_hear_one_vehicle_stop_the_start_naming_both_before_anything_is_armed() {
    // one system id on both ports, as a router sending every vehicle's traffic to every
    // port would give
    let ports = [free_port(), free_port()];
    let swarm = swarm(ports);
    let fakes = [
        Fake::start(
            ports[0],
            Script {
                ardupilot: true,
                system: 1,
                refuse_arm: false,
            },
            Vector3::zeros(),
        ),
        Fake::start(
            ports[1],
            Script {
                ardupilot: false,
                system: 1,
                refuse_arm: false,
            },
            Vector3::zeros(),
        ),
    ];
    let mut fleet = MavFleet::open(&swarm, options()).unwrap();
    let mut states = vec![State::level(Vector3::zeros(), 0.0); 2];
    let mut setpoints =
        vec![Setpoint::full(Vector3::zeros(), Vector3::zeros(), Vector3::zeros()); 2];
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut k = 0;
    let err = loop {
        match fleet.take_off(k, &STARTS, &mut states, &mut setpoints) {
            Err(e) => break e.to_string(),
            Ok(done) => assert!(!done, "took off on one vehicle for two agents"),
        }
        assert!(Instant::now() < deadline, "no error: {:?}", fleet.events());
        k += 1;
    };
    let both = format!(
        "agent 0 (ardupilot, udpin:127.0.0.1:{}) and agent 1 (px4, udpin:127.0.0.1:{}) hear the same vehicle, system 1",
        ports[0], ports[1]
    );
    assert!(err.starts_with(&both), "{err}");
    for i in 0..2 {
        assert_eq!(events(&fleet, i).last().map(String::as_str), Some("error"));
    }
    fleet.finish(false);
    // nothing was armed or commanded; at most the hold before arming went out
    for f in &fakes {
        f.seen(|s| {
            assert!(!s.armed);
            assert!(s
                .commands
                .iter()
                .all(|c| c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL));
            assert!(s.setpoints.iter().all(|sp| sp.type_mask == MASK_HOLD));
        });
    }
}
