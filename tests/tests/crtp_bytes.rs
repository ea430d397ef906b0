//! Every kind of packet the ground side sends a Crazyflie is, byte for byte, the one
//! Bitcraze's cflib 0.1.34 sends for the same values: a few hundred seeded cases (random
//! values and the edges: millimetres truncated toward zero, the int16 limits of a
//! full-state setpoint, quaternions of many yaws and at the rounding edges of their
//! compression, all zeros) are encoded by the `crtp` crate and, in one run of
//! `tests/readers/cflib_encode.py`, by cflib's own API against a fake link (no radio, no
//! network). Where cflib refuses the values (a full-state component beyond ±32.767, a
//! quaternion it cannot normalise, a log block of more than 26 bytes), ours must refuse
//! them too. A log block of more than 9 variables is not among the cases: cflib splits
//! it into a create and an append packet, the crate's `log::encode` makes one packet.

use std::io::Write;
use std::process::{Command, Stdio};

use crtp::commander::{self, FullState};
use crtp::high_level::{self, Command as Hl};
use crtp::log::{self, Control};
use crtp::supervisor::{self, Command as Sup};
use crtp::toc::{self, Subsystem, VarType, PARAM_CORE};
use crtp::{param, platform, CrtpError, Packet};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use swarm_tests::{python, root};

/// The largest TOC id of a case: both TOCs have ids 0 to this, past 255 so that both bytes
/// of an id are seen.
const TOC_LAST: u16 = 300;

/// One packet to send, as the ground side's values.
#[derive(Debug, Clone)]
enum Case {
    FullState(FullState),
    Position([f32; 3], f32),
    Stop,
    NotifySetpointStop(u32),
    /// cflib takes a yaw or `None` (keep the current yaw); so `use_current_yaw` comes
    /// with a yaw of 0 here
    Hl(Hl),
    Sup(Sup),
    ParamWrite {
        id: u16,
        value: f64,
    },
    ParamRead(u16),
    Log(Control),
    TocInfo(Subsystem),
    TocItem(Subsystem, u16),
    ProtocolRequest,
    Ping(f64),
}

/// The two TOCs of the fake vehicle: a type per id (a param's with its flags), the same
/// in every case that names the id.
struct Tocs {
    log: Vec<VarType>,
    param: Vec<(u8, String)>,
}

const TYPES: [VarType; 7] = [
    VarType::U8,
    VarType::U16,
    VarType::U32,
    VarType::I8,
    VarType::I16,
    VarType::I32,
    VarType::F32,
];

impl Tocs {
    fn new(rng: &mut ChaCha8Rng) -> Self {
        let n = usize::from(TOC_LAST) + 1;
        let log = (0..n).map(|_| *TYPES.choose(rng).unwrap()).collect();
        let param = (0..n)
            .map(|id| match id {
                // as the firmware has them
                0 => (0x28, "commander.enHighLevel".to_string()),
                1 => (0x26, "hlCommander.vtoff".to_string()),
                _ => {
                    let t = TYPES.choose(rng).unwrap().code(Subsystem::Param);
                    let core = if rng.gen_bool(0.3) { PARAM_CORE } else { 0 };
                    (t | core, format!("p.i{id}"))
                }
            })
            .collect();
        Self { log, param }
    }

    fn param_type(&self, id: u16) -> VarType {
        VarType::from_code(self.param[usize::from(id)].0, Subsystem::Param).unwrap()
    }
}

impl Case {
    /// The case for cflib_encode.py.
    fn json(&self, tocs: &Tocs) -> Value {
        let f = |x: f32| f64::from(x);
        let f3 = |p: [f32; 3]| p.map(f64::from);
        match self {
            Case::FullState(s) => json!({"kind": "full_state", "p": s.p, "v": s.v, "a": s.a,
                                         "q": s.q, "rates": s.rates}),
            Case::Position(p, yaw) => json!({"kind": "position", "p": f3(*p), "yaw": f(*yaw)}),
            Case::Stop => json!({"kind": "stop"}),
            Case::NotifySetpointStop(ms) => json!({"kind": "notify_setpoint_stop", "ms": ms}),
            Case::Hl(c) => match *c {
                Hl::Takeoff {
                    group,
                    height,
                    yaw,
                    use_current_yaw,
                    duration,
                }
                | Hl::Land {
                    group,
                    height,
                    yaw,
                    use_current_yaw,
                    duration,
                } => {
                    let kind = if matches!(c, Hl::Takeoff { .. }) {
                        "takeoff"
                    } else {
                        "land"
                    };
                    let yaw = (!use_current_yaw).then_some(f(yaw));
                    json!({"kind": kind, "height": f(height), "duration": f(duration),
                           "group": group, "yaw": yaw})
                }
                Hl::GoTo {
                    group,
                    relative,
                    linear,
                    p,
                    yaw,
                    duration,
                } => json!({
                    "kind": "go_to", "p": f3(p), "yaw": f(yaw), "duration": f(duration),
                    "relative": relative, "linear": linear, "group": group}),
                Hl::Stop { group } => json!({"kind": "hl_stop", "group": group}),
                Hl::SetGroupMask(mask) => json!({"kind": "set_group_mask", "mask": mask}),
                Hl::Other(_) => unreachable!("not a command cflib's HighLevelCommander sends"),
            },
            Case::Sup(Sup::Arm(arm)) => json!({"kind": "arm", "arm": arm}),
            Case::Sup(Sup::EmergencyStop) => json!({"kind": "emergency_stop"}),
            Case::Sup(Sup::EmergencyStopWatchdog) => json!({"kind": "emergency_stop_watchdog"}),
            Case::ParamWrite { id, value } => {
                let (t, name) = &tocs.param[usize::from(*id)];
                let value = match tocs.param_type(*id) {
                    VarType::F32 => json!(value),
                    _ => json!(*value as i64),
                };
                json!({"kind": "param_write", "id": id, "type": t, "name": name, "value": value})
            }
            Case::ParamRead(id) => {
                let (t, name) = &tocs.param[usize::from(*id)];
                json!({"kind": "param_read", "id": id, "type": t, "name": name})
            }
            Case::Log(c) => match c {
                Control::Create { block, vars } => {
                    let vars: Vec<_> = vars
                        .iter()
                        .map(|(t, id)| json!([t.code(Subsystem::Log), id]))
                        .collect();
                    json!({"kind": "log_create", "block": block, "vars": vars})
                }
                Control::Start { block, period_10ms } => json!({"kind": "log_start",
                    "block": block, "period_ms": u32::from(*period_10ms) * 10}),
                Control::Stop(b) => json!({"kind": "log_stop", "block": b}),
                Control::Delete(b) => json!({"kind": "log_delete", "block": b}),
                Control::Reset => json!({"kind": "log_reset"}),
                Control::Append { .. } => unreachable!("cflib appends only inside a create"),
            },
            Case::TocInfo(sub) => json!({"kind": "toc_info", "sub": sub_name(*sub)}),
            Case::TocItem(sub, id) => json!({"kind": "toc_item", "sub": sub_name(*sub), "id": id}),
            Case::ProtocolRequest => json!({"kind": "protocol_request"}),
            Case::Ping(t) => json!({"kind": "ping", "t": t}),
        }
    }

    /// The crate's packets for it.
    fn ours(&self, tocs: &Tocs) -> Result<Vec<Packet>, CrtpError> {
        Ok(vec![match self {
            Case::FullState(s) => commander::full_state(s)?,
            Case::Position(p, yaw) => commander::position(*p, *yaw),
            Case::Stop => commander::stop(),
            Case::NotifySetpointStop(ms) => commander::notify_setpoint_stop(*ms),
            Case::Hl(c) => high_level::encode(c),
            Case::Sup(c) => supervisor::encode(*c),
            Case::ParamWrite { id, value } => {
                param::write_request(*id, &tocs.param_type(*id).encode(*value))
            }
            Case::ParamRead(id) => param::read_request(*id),
            Case::Log(c) => log::encode(c)?,
            Case::TocInfo(sub) => toc::info_request(*sub),
            Case::TocItem(sub, id) => toc::item_request(*sub, *id),
            Case::ProtocolRequest => platform::protocol_request(),
            Case::Ping(t) => crtp::packet::echo_ping(*t),
        }])
    }
}

fn sub_name(sub: Subsystem) -> &'static str {
    match sub {
        Subsystem::Log => "log",
        Subsystem::Param => "param",
    }
}

/// A finite f32 of any magnitude (any bit pattern), or an everyday one.
fn any_f32(rng: &mut ChaCha8Rng) -> f32 {
    match rng.gen_range(0..6) {
        0 => loop {
            let x = f32::from_bits(rng.gen());
            if x.is_finite() {
                break x;
            }
        },
        1 => *[
            0.0,
            -0.0,
            f32::MIN_POSITIVE,
            -f32::MAX,
            f32::MAX,
            1e-45,
            0.1,
            -2.5,
        ]
        .choose(rng)
        .unwrap(),
        _ => rng.gen_range(-10.0..10.0),
    }
}

fn any_f32s<const N: usize>(rng: &mut ChaCha8Rng) -> [f32; N] {
    std::array::from_fn(|_| any_f32(rng))
}

/// A full-state component (m, m/s, m/s^2 or rad/s): mostly flyable, often at an edge of
/// cflib's `int(v * 1000)` into an int16 (on either side of ±32.767 and ±32.768, just
/// under a whole millimetre on either side of zero), sometimes far beyond.
fn component(rng: &mut ChaCha8Rng) -> f64 {
    const EDGES: [f64; 20] = [
        0.0,
        -0.0,
        0.0019,
        -0.0015,
        -0.0009,
        0.0009,
        9.9e-4,
        -1e-300,
        0.3,
        0.1234,
        32.767,
        -32.767,
        32.7679999,
        -32.7679999,
        32.768,
        -32.768,
        -32.7689,
        32.76801,
        33.0,
        -1e9,
    ];
    match rng.gen_range(0..10) {
        0..=2 => *EDGES.choose(rng).unwrap(),
        3 => rng.gen_range(-32.9..32.9),
        4 => {
            // within a micrometre of a whole millimetre, either sign
            let mm = f64::from(rng.gen_range(-32_767..=32_767));
            (mm + rng.gen_range(-1e-3..1e-3)) / 1000.0
        }
        _ => rng.gen_range(-5.0..5.0),
    }
}

/// An attitude: of a yaw alone (the swarm's), of a yaw from the ones around the axes'
/// quarter turns, any rotation, one not of unit length, or the identity's two forms.
fn quaternion(rng: &mut ChaCha8Rng) -> [f64; 4] {
    use std::f64::consts::PI;
    let yaw_q = |yaw: f64| [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()];
    match rng.gen_range(0..8) {
        0 => *[
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, -1.0],
            [0.5, 0.5, 0.5, 0.5],
        ]
        .choose(rng)
        .unwrap(),
        1 => yaw_q(f64::from(rng.gen_range(-8..=8)) * PI / 4.0),
        2 => {
            let q: [f64; 4] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
            if q.iter().all(|c| c.abs() < 1e-3) {
                [0.0, 0.0, 0.0, 1.0]
            } else {
                q
            }
        }
        3 => yaw_q(rng.gen_range(-PI..PI)).map(|c| c * 2.5),
        4 | 5 => edge_yaw(rng.gen_range(1..=511), rng.gen_range(-4..=4), rng.gen()),
        _ => yaw_q(rng.gen_range(-2.0 * PI..2.0 * PI)),
    }
}

/// The yaw quaternion whose z is `bits` units in the last place from where the 9-bit
/// magnitude of z rounds up to `k` (511 |z| sqrt(2) + 0.5 = k), negative unless `positive`.
fn edge_yaw(k: u32, bits: i64, positive: bool) -> [f64; 4] {
    let edge = (f64::from(k) - 0.5) / 511.0 * std::f64::consts::FRAC_1_SQRT_2;
    let z = f64::from_bits(edge.to_bits().wrapping_add_signed(bits));
    let z = if positive { z } else { -z };
    [0.0, 0.0, z, (1.0 - z * z).sqrt()]
}

fn full_state(rng: &mut ChaCha8Rng) -> FullState {
    let mut three = || [component(rng), component(rng), component(rng)];
    let (p, v, a, rates) = (three(), three(), three(), three());
    FullState {
        p,
        v,
        a,
        q: quaternion(rng),
        rates,
    }
}

/// A value a parameter of type `t` can have: its extremes, zero, or any in between.
fn param_value(t: VarType, rng: &mut ChaCha8Rng) -> f64 {
    let (lo, hi) = match t {
        VarType::U8 => (0.0, 255.0),
        VarType::U16 => (0.0, 65_535.0),
        VarType::U32 => (0.0, f64::from(u32::MAX)),
        VarType::I8 => (-128.0, 127.0),
        VarType::I16 => (-32_768.0, 32_767.0),
        VarType::I32 => (f64::from(i32::MIN), f64::from(i32::MAX)),
        VarType::F32 => {
            return match rng.gen_range(0..3) {
                0 => f64::from(any_f32(rng)),
                // not an f32: both round it to the nearest one
                _ => rng.gen_range(-1e6..1e6),
            };
        }
    };
    match rng.gen_range(0..4) {
        0 => *[lo, hi, 0.0].choose(rng).unwrap(),
        _ => rng.gen_range(lo..=hi).round(),
    }
}

fn log_case(rng: &mut ChaCha8Rng, tocs: &Tocs) -> Control {
    // cflib numbers blocks 0 to 254
    let block = rng.gen_range(0..=254u8);
    match rng.gen_range(0..6) {
        0 | 1 => {
            // up to 9 variables (one packet), at most 26 bytes or, sometimes, more
            let n = rng.gen_range(1..=9);
            let vars = (0..n)
                .map(|_| {
                    let id = rng.gen_range(0..=TOC_LAST);
                    (tocs.log[usize::from(id)], id)
                })
                .collect();
            Control::Create { block, vars }
        }
        2 => Control::Start {
            block,
            period_10ms: rng.gen_range(1..=254),
        },
        3 => Control::Stop(block),
        4 => Control::Delete(block),
        _ => Control::Reset,
    }
}

fn cases(rng: &mut ChaCha8Rng, tocs: &Tocs) -> Vec<Case> {
    let zeros = FullState {
        p: [0.0; 3],
        v: [0.0; 3],
        a: [0.0; 3],
        q: [0.0, 0.0, 0.0, 1.0],
        rates: [0.0; 3],
    };
    // the fixed ones first: every kind at least once
    let mut out = vec![
        Case::FullState(zeros),
        Case::FullState(FullState {
            p: [33.0, 0.0, 0.0],
            ..zeros
        }),
        Case::FullState(FullState {
            rates: [0.0, 0.0, -32.7681],
            ..zeros
        }),
        Case::FullState(FullState {
            p: [-0.0015, 0.0019, -0.0009],
            ..zeros
        }),
        Case::Position([0.0; 3], 0.0),
        Case::Stop,
        Case::NotifySetpointStop(0),
        Case::NotifySetpointStop(u32::MAX),
        Case::Hl(Hl::Stop {
            group: high_level::ALL_GROUPS,
        }),
        Case::Hl(Hl::SetGroupMask(0)),
        Case::Sup(Sup::Arm(true)),
        Case::Sup(Sup::Arm(false)),
        Case::Sup(Sup::EmergencyStop),
        Case::Sup(Sup::EmergencyStopWatchdog),
        Case::ParamWrite { id: 0, value: 1.0 },
        Case::ParamWrite { id: 1, value: 0.25 },
        Case::ParamRead(0),
        Case::ParamRead(TOC_LAST),
        Case::Log(Control::Reset),
        Case::ProtocolRequest,
        // the ground side's ping times: seconds since its start, and a day in
        Case::Ping(0.0),
        Case::Ping(0.1234567),
        Case::Ping(86_400.5),
        // cflib cannot compress these: 0/0, or too small to square
        Case::FullState(FullState {
            q: [0.0; 4],
            ..zeros
        }),
        Case::FullState(FullState {
            q: [1e-200; 4],
            ..zeros
        }),
    ];
    // yaws whose z is within a few bits of a rounding edge of the 9-bit magnitude, all
    // around it
    for k in [1, 2, 3, 100, 255, 256, 300, 361, 500, 511] {
        for bits in -4..=4 {
            let q = edge_yaw(k, bits, bits % 2 == 0);
            out.push(Case::FullState(FullState { q, ..zeros }));
        }
    }
    // a block of 26 value bytes, the most a block may have, and one of 28: refused by both
    let of = |t: VarType| (0..=TOC_LAST).filter(move |id| tocs.log[usize::from(*id)] == t);
    let floats: Vec<_> = of(VarType::F32)
        .take(7)
        .map(|id| (VarType::F32, id))
        .collect();
    let u16 = of(VarType::U16)
        .next()
        .map(|id| (VarType::U16, id))
        .unwrap();
    let full = [&floats[..6], &[u16]].concat();
    out.push(Case::Log(Control::Create {
        block: 7,
        vars: full,
    }));
    out.push(Case::Log(Control::Create {
        block: 8,
        vars: floats,
    }));
    for sub in [Subsystem::Log, Subsystem::Param] {
        out.push(Case::TocInfo(sub));
        out.extend([0, 1, 255, 256, TOC_LAST].map(|id| Case::TocItem(sub, id)));
    }
    for _ in 0..500 {
        let f = |rng: &mut ChaCha8Rng| any_f32(rng);
        let group = |rng: &mut ChaCha8Rng| if rng.gen_bool(0.5) { 0 } else { rng.gen() };
        let case = match rng.gen_range(0..16) {
            0..=3 => Case::FullState(full_state(rng)),
            4 => Case::Position(any_f32s(rng), f(rng)),
            5 => Case::NotifySetpointStop(rng.gen()),
            6 | 7 => {
                let keep = rng.gen_bool(0.3);
                let (group, height, duration) = (group(rng), f(rng), f(rng));
                let yaw = if keep { 0.0 } else { f(rng) };
                Case::Hl(if rng.gen_bool(0.5) {
                    Hl::Takeoff {
                        group,
                        height,
                        yaw,
                        use_current_yaw: keep,
                        duration,
                    }
                } else {
                    Hl::Land {
                        group,
                        height,
                        yaw,
                        use_current_yaw: keep,
                        duration,
                    }
                })
            }
            8 => Case::Hl(Hl::GoTo {
                group: group(rng),
                relative: rng.gen(),
                linear: rng.gen(),
                p: any_f32s(rng),
                yaw: f(rng),
                duration: f(rng),
            }),
            9 => Case::Hl(if rng.gen() {
                Hl::Stop { group: group(rng) }
            } else {
                Hl::SetGroupMask(rng.gen())
            }),
            10 => Case::Sup(
                *[
                    Sup::Arm(true),
                    Sup::Arm(false),
                    Sup::EmergencyStop,
                    Sup::EmergencyStopWatchdog,
                ]
                .choose(rng)
                .unwrap(),
            ),
            11 => {
                let id = rng.gen_range(0..=TOC_LAST);
                Case::ParamWrite {
                    id,
                    value: param_value(tocs.param_type(id), rng),
                }
            }
            12 => Case::ParamRead(rng.gen_range(0..=TOC_LAST)),
            13 | 14 => Case::Log(log_case(rng, tocs)),
            _ => {
                let sub = if rng.gen() {
                    Subsystem::Log
                } else {
                    Subsystem::Param
                };
                if rng.gen_bool(0.2) {
                    Case::TocInfo(sub)
                } else {
                    Case::TocItem(sub, rng.gen_range(0..=TOC_LAST))
                }
            }
        };
        out.push(case);
    }
    out
}

fn hex(packets: &[Packet]) -> String {
    packets
        .iter()
        .map(|p| {
            p.to_bytes()
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect::<String>()
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// cflib's packets for every case, in order: the hex of each, or its refusal.
fn cflib(cases: &[Value]) -> Vec<Result<String, String>> {
    let script = root().join("tests/readers/cflib_encode.py");
    let mut child = Command::new(python())
        .arg(&script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the readers' Python");
    let input = serde_json::to_vec(cases).unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(&input)
        .expect("write the cases");
    let out = child.wait_with_output().expect("run cflib_encode.py");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{} failed ({}):\n{err}",
        script.display(),
        out.status
    );
    let answers: Vec<Value> = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("cflib_encode.py printed no JSON list ({e}):\n{err}"));
    assert_eq!(
        answers.len(),
        cases.len(),
        "cflib_encode.py answered another number of cases"
    );
    answers
        .into_iter()
        .map(|a| match a {
            Value::String(h) => Ok(h),
            Value::Object(o) => Err(o["error"].as_str().unwrap_or("?").to_string()),
            other => panic!("cflib_encode.py answered {other}"),
        })
        .collect()
}

#[test]
fn every_packet_the_ground_sends_is_cflibs_byte_for_byte() {
    let mut rng = ChaCha8Rng::seed_from_u64(0xC7_2024);
    let tocs = Tocs::new(&mut rng);
    let cases = cases(&mut rng, &tocs);
    let inputs: Vec<Value> = cases.iter().map(|c| c.json(&tocs)).collect();
    let theirs = cflib(&inputs);

    let mut refused = 0;
    let mut kinds = std::collections::BTreeSet::new();
    for (i, ((case, input), theirs)) in cases.iter().zip(&inputs).zip(&theirs).enumerate() {
        kinds.insert(input["kind"].as_str().unwrap().to_string());
        let ours = case.ours(&tocs);
        match (&ours, theirs) {
            (Ok(p), Ok(h)) => assert_eq!(
                &hex(p),
                h,
                "case {i}: the crate's bytes (left) are not cflib's (right) for {input}\n{case:?}"
            ),
            (Err(_), Err(_)) => refused += 1,
            _ => panic!(
                "case {i}: the crate says {:?}, cflib says {theirs:?}, for {input}\n{case:?}",
                ours.map(|p| hex(&p))
            ),
        }
    }
    // the refusals cflib makes are there, and are the crate's: the full-state setpoints
    // beyond the int16 range (struct.error) and of quaternions it cannot compress
    // (int() of a NaN or an infinity), and some log blocks too long
    let beyond: Vec<_> = cases
        .iter()
        .zip(&theirs)
        .filter_map(|(c, t)| match (c, t) {
            (Case::FullState(s), Err(e)) => Some((s, e)),
            _ => None,
        })
        .collect();
    let mut beyond_int16 = 0;
    for (s, e) in &beyond {
        let milli = [s.p, s.v, s.a, s.rates].concat();
        let int16 = -32_768.0..=32_767.0;
        if milli.iter().any(|x| !int16.contains(&(x * 1000.0).trunc())) {
            beyond_int16 += 1;
            assert!(e.starts_with("struct.error"), "cflib refused {s:?}: {e}");
        } else {
            assert!(
                e.contains("cannot convert float"),
                "cflib refused {s:?}: {e}"
            );
        }
        assert!(
            matches!(commander::full_state(s), Err(CrtpError::Range { .. })),
            "{s:?} is not refused by the crate as out of range"
        );
    }
    assert!(
        beyond_int16 >= 10,
        "only {beyond_int16} full-state setpoints beyond the int16 range"
    );
    assert!(refused > beyond.len(), "no log block was refused");
    assert_eq!(kinds.len(), 23, "every kind of case is there: {kinds:?}");
    assert!(cases.len() >= 400);
}
