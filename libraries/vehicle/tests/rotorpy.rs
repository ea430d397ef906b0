//! The quadrotor model and its controller against the reference implementation they follow,
//! rotorpy 3.0.0 (`tests/readers/rotorpy_reference.py` runs it), at three levels: the state
//! derivative at random states and rotor speeds (1e-12 relative), the controller's rotor
//! command at random states and setpoints (1e-9 relative), and a 10 s closed-loop flight
//! along a 'Z' of position references against rotorpy integrated by DOP853 at rtol 1e-11,
//! each holding its own controller's command over every tick (1e-6 m at every tick).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use nalgebra::{Vector3, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use vehicle::{Params, Quadrotor, Se3Control, Setpoint, State};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs the reference on `cases` in `mode` and returns its answer.
fn rotorpy(mode: &str, cases: &Value) -> Value {
    let python = root().join("target/venv/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run scripts/setup.sh --readers (scripts/test.sh does), which installs rotorpy",
        python.display()
    );
    let mut child = Command::new(python)
        .arg(root().join("tests/readers/rotorpy_reference.py"))
        .arg(mode)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the readers' python starts");
    let input = serde_json::to_vec(cases).unwrap();
    let mut stdin = child.stdin.take().unwrap();
    // written from a thread so that a reference that answers early cannot deadlock us
    let writer = std::thread::spawn(move || stdin.write_all(&input));
    let out = child
        .wait_with_output()
        .expect("the reference runs to its end");
    writer
        .join()
        .unwrap()
        .expect("the cases reach the reference");
    assert!(
        out.status.success(),
        "rotorpy_reference.py {mode} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the reference answers JSON")
}

fn v3(v: &Vector3<f64>) -> Value {
    json!([v.x, v.y, v.z])
}

fn v4(v: &Vector4<f64>) -> Value {
    json!([v[0], v[1], v[2], v[3]])
}

fn state_json(s: &State) -> Value {
    json!({ "p": v3(&s.p), "v": v3(&s.v), "q": v4(&s.q), "w": v3(&s.w), "eta": v4(&s.eta) })
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("an array of numbers")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

/// The largest difference of `ours` from `theirs`, relative to the size of `theirs`.
fn relative(ours: &[f64], theirs: &[f64]) -> f64 {
    assert_eq!(ours.len(), theirs.len());
    let scale = theirs
        .iter()
        .fold(0.0f64, |m, x| m.max(x.abs()))
        .max(1e-300);
    ours.iter()
        .zip(theirs)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        / scale
}

/// A random state: anywhere in a 4 m box, fast, tumbling, any rotor speeds, and a
/// quaternion off unit norm by up to 10 % (RK4's inner stages evaluate such states).
fn random_state(rng: &mut ChaCha8Rng) -> State {
    let mut q = Vector4::from_fn(|_, _| rng.gen_range(-1.0..1.0));
    q *= rng.gen_range(0.9..1.1) / q.norm();
    State {
        p: Vector3::new(
            rng.gen_range(-2.0..2.0),
            rng.gen_range(-2.0..2.0),
            rng.gen_range(0.01..3.0),
        ),
        v: Vector3::from_fn(|_, _| rng.gen_range(-3.0..3.0)),
        q,
        w: Vector3::from_fn(|_, _| rng.gen_range(-5.0..5.0)),
        eta: Vector4::from_fn(|_, _| rng.gen_range(0.0..2500.0)),
    }
}

#[test]
fn the_state_derivative_is_rotorpys_to_1e_12() {
    let model = Quadrotor::new(Params::crazyflie()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(26);
    let mut cases = Vec::new();
    for i in 0..300 {
        let mut s = random_state(&mut rng);
        // some on the ground, pushed into it or lifted off it by their rotors
        if i % 10 == 0 {
            s.p.z = if i % 20 == 0 { 0.0 } else { 0.0005 };
        }
        let eta_c = Vector4::from_fn(|_, _| rng.gen_range(-100.0..2600.0));
        cases.push((s, eta_c));
    }
    let input: Vec<Value> = cases
        .iter()
        .map(|(s, c)| json!({ "state": state_json(s), "eta_c": v4(c) }))
        .collect();
    let answers = rotorpy("derivative", &Value::Array(input));
    let mut worst = 0.0f64;
    for ((s, eta_c), theirs) in cases.iter().zip(answers.as_array().unwrap()) {
        let d = model.derivative(s, eta_c);
        for (field, ours) in [
            ("p", d.p.as_slice()),
            ("v", d.v.as_slice()),
            ("q", d.q.as_slice()),
            ("w", d.w.as_slice()),
            ("eta", d.eta.as_slice()),
        ] {
            let e = relative(ours, &numbers(&theirs[field]));
            assert!(e <= 1e-12, "d{field}/dt of {s:?} under {eta_c:?}: ours {ours:?}, rotorpy's {}, relative difference {e:e}", theirs[field]);
            worst = worst.max(e);
        }
    }
    eprintln!(
        "state derivative: {} cases, largest relative difference {worst:e}",
        cases.len()
    );
}

#[test]
fn the_rotor_command_is_rotorpys_to_1e_9() {
    let params = Params::crazyflie();
    let control = Se3Control::new(&params).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(27);
    let mut cases = Vec::new();
    for i in 0..300 {
        let mut s = random_state(&mut rng);
        s.q /= s.q.norm();
        let mut sp = Setpoint {
            p: [0; 3].map(|_| Some(rng.gen_range(-2.0..2.0))),
            v: [0; 3].map(|_| Some(rng.gen_range(-2.0..2.0))),
            a: Vector3::from_fn(|_, _| rng.gen_range(-4.0..4.0)),
            yaw: rng.gen_range(-3.0..3.0),
            yaw_rate: rng.gen_range(-2.0..2.0),
        };
        // every third: the acceleration-only setpoint of the "measured" mode on x-y
        if i % 3 == 0 {
            sp.p[0] = None;
            sp.p[1] = None;
            sp.v[0] = None;
            sp.v[1] = None;
        }
        cases.push((s, sp));
    }
    let option = |x: &Option<f64>| x.map_or(Value::Null, |x| json!(x));
    let input: Vec<Value> = cases
        .iter()
        .map(|(s, sp)| {
            json!({ "state": state_json(s), "setpoint": {
                "p": sp.p.iter().map(option).collect::<Vec<_>>(),
                "v": sp.v.iter().map(option).collect::<Vec<_>>(),
                "a": v3(&sp.a), "yaw": sp.yaw, "yaw_rate": sp.yaw_rate } })
        })
        .collect();
    let answers = rotorpy("control", &Value::Array(input));
    let mut worst = 0.0f64;
    for ((s, sp), theirs) in cases.iter().zip(answers.as_array().unwrap()) {
        let cmd = control.update(s, sp);
        let e = relative(cmd.eta_c.as_slice(), &numbers(&theirs["eta_c"]));
        assert!(
            e <= 1e-9,
            "rotor command at {s:?} for {sp:?}: ours {:?}, rotorpy's {}, relative difference {e:e}",
            cmd.eta_c,
            theirs["eta_c"]
        );
        let t =
            (cmd.thrust - theirs["thrust"].as_f64().unwrap()).abs() / cmd.thrust.abs().max(1e-300);
        assert!(
            t <= 1e-9,
            "thrust at {s:?}: ours {}, rotorpy's {}",
            cmd.thrust,
            theirs["thrust"]
        );
        worst = worst.max(e);
    }
    eprintln!(
        "rotor command: {} cases, largest relative difference {worst:e}",
        cases.len()
    );
}

/// The 'Z' at 1 m: from (0, 1) right to (1, 1), diagonally down to (0, 0), right to (1, 0),
/// at constant speed between half a second of hold at each end, as position and velocity
/// references (no acceleration feed-forward: the corners are steps of velocity).
fn z_reference(t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let corners = [
        Vector3::new(0.0, 1.0, 1.0),
        Vector3::new(1.0, 1.0, 1.0),
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(1.0, 0.0, 1.0),
    ];
    let lengths: Vec<f64> = corners.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
    let total: f64 = lengths.iter().sum();
    let speed = total / 9.0;
    let mut s = ((t - 0.5) * speed).clamp(0.0, total);
    for (i, l) in lengths.iter().enumerate() {
        if s <= *l || i == lengths.len() - 1 {
            let dir = (corners[i + 1] - corners[i]) / *l;
            let moving = t > 0.5 && t < 9.5;
            return (
                corners[i] + dir * s.min(*l),
                if moving {
                    dir * speed
                } else {
                    Vector3::zeros()
                },
            );
        }
        s -= l;
    }
    unreachable!("the loop returns on its last segment")
}

#[test]
fn a_closed_loop_z_flight_is_rotorpys_to_a_micrometre() {
    let params = Params::crazyflie();
    let model = Quadrotor::new(params.clone()).unwrap();
    let control = Se3Control::new(&params).unwrap();
    let dt = 0.001;
    let ticks = 10_000;
    let start = State::level(Vector3::new(0.0, 1.0, 1.0), params.hover_rotor_speed());
    let setpoints: Vec<Setpoint> = (0..ticks)
        .map(|k| {
            let (p, v) = z_reference(k as f64 * dt);
            Setpoint::full(p, v, Vector3::zeros())
        })
        .collect();
    let case = json!({
        "dt": dt, "rtol": 1e-11, "atol": 1e-12, "start": state_json(&start),
        "setpoints": setpoints.iter().map(|sp| json!({
            "p": sp.p, "v": sp.v, "a": v3(&sp.a), "yaw": sp.yaw, "yaw_rate": sp.yaw_rate })).collect::<Vec<_>>(),
    });
    let path = rotorpy("flight", &case);
    let path = path.as_array().unwrap();
    assert_eq!(path.len(), ticks);
    let mut s = start;
    let mut worst = 0.0f64;
    let mut farthest = 0.0f64;
    for (k, (sp, theirs)) in setpoints.iter().zip(path).enumerate() {
        let cmd = control.update(&s, sp);
        s = model.step(&s, &cmd.eta_c, dt, 1);
        let p = numbers(&theirs["p"]);
        let e = (s.p - Vector3::new(p[0], p[1], p[2])).norm();
        assert!(
            e <= 1e-6,
            "tick {k} (t = {:.3} s): ours at {:?}, rotorpy's at {p:?}: {e:e} m apart",
            (k + 1) as f64 * dt,
            s.p
        );
        worst = worst.max(e);
        farthest = farthest
            .max((s.p - Vector3::new(sp.p[0].unwrap(), sp.p[1].unwrap(), sp.p[2].unwrap())).norm());
    }
    // the flight itself: it tracked the Z (a model that does not fly would fail here too)
    assert!(
        farthest < 0.2,
        "the vehicle strayed {farthest} m from its reference"
    );
    // it overshoots the last corner, a step of velocity, and is coming back half a second on
    assert!(
        (s.p - Vector3::new(1.0, 0.0, 1.0)).norm() < 0.1,
        "it ended at {:?}, not at the Z's end",
        s.p
    );
    eprintln!("Z flight: {ticks} ticks, largest distance from rotorpy's {worst:e} m, largest tracking error {farthest:.3} m");
}
