//! `[vehicle]`: the quadrotors of `model = "quadrotor"`. The parameters start from a
//! built-in set, any of them overridden under the reference implementation's name; what a
//! model cannot fly (a non-positive mass, rotors that cannot lift it) is an error at the
//! key to change, and an input bound the vehicle cannot deliver is a warning.

use std::ops::Range;

use toml::Spanned;

use super::super::raw::{RawFile, RawVehicle};
use super::super::{Feedback, Model, VehicleSpec};
use super::top::Top;
use super::Validator;

/// A built-in parameter set: its name in `[vehicle] params`, and the set.
type BuiltIn = (&'static str, fn() -> vehicle::Params);

/// The built-in parameter sets.
const BUILT_IN: &[BuiltIn] = &[("crazyflie", vehicle::Params::crazyflie)];

/// The most RK4 steps a tick may ask for: more is a smaller `dt`'s job.
const MAX_SUBSTEPS: i64 = 1000;

/// What a scalar override must be, beyond finite.
#[derive(Clone, Copy)]
enum Range0 {
    /// `> 0`
    Positive,
    /// `>= 0`
    NonNegative,
    /// any finite number
    Any,
}

/// A scalar parameter of [`vehicle::Params`]: its name in the file, the range it must be
/// in, and where it goes.
type Scalar = (
    &'static str,
    Range0,
    fn(&RawVehicle) -> &Option<Spanned<f64>>,
    fn(&mut vehicle::Params) -> &mut f64,
);

/// Every scalar override, one row each: the table that replaces a chain of `if`s.
const SCALARS: &[Scalar] = &[
    ("mass", Range0::Positive, |r| &r.mass, |p| &mut p.mass),
    ("Ixx", Range0::Positive, |r| &r.ixx, |p| &mut p.ixx),
    ("Iyy", Range0::Positive, |r| &r.iyy, |p| &mut p.iyy),
    ("Izz", Range0::Positive, |r| &r.izz, |p| &mut p.izz),
    ("Ixy", Range0::Any, |r| &r.ixy, |p| &mut p.ixy),
    ("Iyz", Range0::Any, |r| &r.iyz, |p| &mut p.iyz),
    ("Ixz", Range0::Any, |r| &r.ixz, |p| &mut p.ixz),
    ("c_Dx", Range0::NonNegative, |r| &r.c_dx, |p| &mut p.c_d.x),
    ("c_Dy", Range0::NonNegative, |r| &r.c_dy, |p| &mut p.c_d.y),
    ("c_Dz", Range0::NonNegative, |r| &r.c_dz, |p| &mut p.c_d.z),
    ("k_eta", Range0::Positive, |r| &r.k_eta, |p| &mut p.k_eta),
    ("k_m", Range0::NonNegative, |r| &r.k_m, |p| &mut p.k_m),
    ("k_d", Range0::NonNegative, |r| &r.k_d, |p| &mut p.k_d),
    ("k_z", Range0::NonNegative, |r| &r.k_z, |p| &mut p.k_z),
    ("k_h", Range0::NonNegative, |r| &r.k_h, |p| &mut p.k_h),
    (
        "k_flap",
        Range0::NonNegative,
        |r| &r.k_flap,
        |p| &mut p.k_flap,
    ),
    ("tau_m", Range0::Positive, |r| &r.tau_m, |p| &mut p.tau_m),
    (
        "rotor_speed_min",
        Range0::NonNegative,
        |r| &r.rotor_speed_min,
        |p| &mut p.rotor_speed_min,
    ),
    (
        "rotor_speed_max",
        Range0::Positive,
        |r| &r.rotor_speed_max,
        |p| &mut p.rotor_speed_max,
    ),
    ("kp_att", Range0::Positive, |r| &r.kp_att, |p| &mut p.kp_att),
    ("kd_att", Range0::Positive, |r| &r.kd_att, |p| &mut p.kd_att),
];

impl Validator<'_> {
    /// The vehicles of a quadrotor file; `None` for the other models (whose files must not
    /// have the table) and when the table has errors (they are in `errors`).
    pub(in crate::graph_file) fn vehicle(
        &mut self,
        raw: &RawFile,
        top: &Top,
        gamma: f64,
        delta: f64,
    ) -> Option<VehicleSpec> {
        let table = raw.vehicle.as_ref();
        if top.model != Model::Quadrotor {
            if let Some(t) = table {
                self.err(
                    t.span(),
                    format!(
                        "[vehicle] is for model = \"quadrotor\" only, and this file's model is \"{}\": remove the table or set model = \"quadrotor\"",
                        top.model
                    ),
                );
            }
            return None;
        }
        let model_span = raw.model.as_ref().map_or(0..0, |m| m.span());
        let table_span = table.map_or(model_span.clone(), |t| t.span());
        let empty = RawVehicle::default();
        let r = table.map_or(&empty, |t| t.get_ref());
        let before = self.errors.len();

        let params_name = r
            .params
            .as_ref()
            .map_or("crazyflie".to_string(), |p| p.get_ref().clone());
        let mut params = match BUILT_IN.iter().find(|(n, _)| *n == params_name) {
            Some((_, f)) => f(),
            None => {
                let names: Vec<&str> = BUILT_IN.iter().map(|(n, _)| *n).collect();
                let span = r.params.as_ref().map_or(0..0, |p| p.span());
                self.err(
                    span,
                    format!(
                        "vehicle.params = {params_name:?} is no built-in parameter set: use one of {names:?} and override single parameters beside it (e.g. mass = 0.034)"
                    ),
                );
                vehicle::Params::crazyflie()
            }
        };
        let mut overridden = Vec::new();
        let mut spans: Vec<(&'static str, Range<usize>)> = Vec::new();
        for &(name, range, get, set) in SCALARS {
            let Some(v) = get(r) else { continue };
            let x = *v.get_ref();
            let ok = x.is_finite()
                && match range {
                    Range0::Positive => x > 0.0,
                    Range0::NonNegative => x >= 0.0,
                    Range0::Any => true,
                };
            if !ok {
                let must = match range {
                    Range0::Positive => "a finite number greater than 0",
                    Range0::NonNegative => "a finite number, 0 or more",
                    Range0::Any => "a finite number",
                };
                self.err(v.span(), format!("vehicle.{name} = {x} must be {must}"));
            }
            *set(&mut params) = x;
            overridden.push(name.to_string());
            spans.push((name, v.span()));
        }
        if let Some(d) = &r.arm_length {
            let x = *d.get_ref();
            if x.is_finite() && x > 0.0 {
                // the rotors stay on their diagonals, at the new distance from the centre
                let old = params.rotor_pos[0].norm();
                for pos in params.rotor_pos.iter_mut() {
                    *pos *= x / old;
                }
            } else {
                self.err(
                    d.span(),
                    format!("vehicle.arm_length = {x} must be a finite number greater than 0"),
                );
            }
            overridden.push("arm_length".to_string());
            spans.push(("rotor_pos", d.span()));
        }
        for (name, v, dst) in [
            ("kp_pos", &r.kp_pos, &mut params.kp_pos),
            ("kd_pos", &r.kd_pos, &mut params.kd_pos),
        ] {
            let Some(v) = v else { continue };
            let x = v.get_ref();
            if x.len() != 3 || x.iter().any(|c| !(c.is_finite() && *c > 0.0)) {
                self.err(
                    v.span(),
                    format!("vehicle.{name} = {x:?} must be 3 finite numbers greater than 0 (world x, y, z gains)"),
                );
            } else {
                *dst = nalgebra::Vector3::new(x[0], x[1], x[2]);
            }
            overridden.push(name.to_string());
        }
        if self.errors.len() == before {
            if let Err(vehicle::VehicleError::Param { name, why }) = params.validate() {
                // the key named, else the override that made the set unflyable (the last)
                let span = spans
                    .iter()
                    .find(|(n, _)| *n == name)
                    .or(spans.last())
                    .map_or(table_span.clone(), |(_, s)| s.clone());
                self.err(
                    span,
                    format!("[vehicle] cannot be flown: {why} ({name}); change the overrides (the built-in set {params_name:?} flies)"),
                );
            }
        }

        let altitude = match (&r.altitude, top.dim) {
            (Some(a), 2) => {
                let x = *a.get_ref();
                if !(x.is_finite() && x > 0.0) {
                    self.err(
                        a.span(),
                        format!("vehicle.altitude = {x} must be a height above the ground, greater than 0 m (the paper's flights: 1.0)"),
                    );
                }
                Some(x)
            }
            (Some(a), _) => {
                self.err(
                    a.span(),
                    "vehicle.altitude is for dim = 2 only: with dim = 3 every vehicle's height is its third coordinate; remove altitude",
                );
                None
            }
            (None, 2) => {
                self.err(
                    table_span.clone(),
                    "model = \"quadrotor\" with dim = 2 flies the formation in x-y at a held height: add altitude = 1.0 (m) to [vehicle]",
                );
                None
            }
            (None, _) => None,
        };
        let substeps = match &r.substeps {
            None => 1,
            Some(s) => {
                let x = *s.get_ref();
                if !(1..=MAX_SUBSTEPS).contains(&x) {
                    self.err(
                        s.span(),
                        format!("vehicle.substeps = {x} must be a whole number from 1 to {MAX_SUBSTEPS} (RK4 steps per tick)"),
                    );
                }
                x.clamp(1, MAX_SUBSTEPS) as u32
            }
        };
        let takeoff_speed = r.takeoff_speed.as_ref().map(|s| {
            let x = *s.get_ref();
            if !(x.is_finite() && x > 0.0 && x <= 5.0) {
                self.err(
                    s.span(),
                    format!("vehicle.takeoff_speed = {x} must be a climb speed in (0, 5] m/s (the paper's flights: about 0.3)"),
                );
            }
            x
        });
        let feedback = r
            .feedback
            .as_ref()
            .map_or(Feedback::Reference, |f| *f.get_ref());
        self.starts(raw, top, takeoff_speed.is_some());
        if self.errors.len() > before {
            return None;
        }
        self.deliverable(&params, top.dim, gamma, delta, table_span);
        Some(VehicleSpec {
            params_name,
            params,
            overridden,
            feedback,
            altitude,
            substeps,
            takeoff_speed,
        })
    }

    /// Where the vehicles start: above the ground with `dim = 3`, and at rest when they
    /// take off (the climb ends hovering at the start, so that is the state the protocol
    /// starts from).
    fn starts(&mut self, raw: &RawFile, top: &Top, takeoff: bool) {
        let leader = raw.leader.get_ref();
        let agents = std::iter::once(("leader", &leader.p, &leader.v))
            .chain(raw.follower.iter().map(|f| ("follower", &f.p, &f.v)));
        for (i, (who, p, v)) in agents.enumerate() {
            let name = if i == 0 {
                who.to_string()
            } else {
                format!("{who} {}", raw.follower[i - 1].id.get_ref())
            };
            if top.dim == 3 && p.get_ref().len() == 3 && p.get_ref()[2] <= 0.0 {
                self.err(
                    p.span(),
                    format!("{name} starts at z = {} but a quadrotor starts above the ground (z = 0): give a height greater than 0", p.get_ref()[2]),
                );
            }
            if let (true, Some(v)) = (takeoff, v) {
                if v.get_ref().iter().any(|c| *c != 0.0) {
                    self.err(
                        v.span(),
                        format!("{name} v = {:?}, but with vehicle.takeoff_speed the vehicles climb to their start and hover there, so the protocol starts them at rest: set v to zeros or remove it", v.get_ref()),
                    );
                }
            }
        }
    }

    /// Warns when a bound asks for more than the vehicle's thrust gives: horizontally
    /// `g sqrt(TW^2 - 1)` at a held height, vertically `g (TW - 1)` up.
    fn deliverable(
        &mut self,
        params: &vehicle::Params,
        dim: usize,
        gamma: f64,
        delta: f64,
        span: Range<usize>,
    ) {
        let level = params.max_level_acceleration();
        let up = vehicle::G * (params.thrust_to_weight() - 1.0);
        for (what, bound) in [
            ("followers.input_bound (Delta)", delta),
            ("leader.input_bound (gamma)", gamma),
        ] {
            if bound > level {
                self.warn(
                    span.clone(),
                    format!("{what} = {bound} m/s^2 is more than the vehicle can hold level ({level:.2} m/s^2 at thrust-to-weight {:.2}): a saturated command will not be flown as asked", params.thrust_to_weight()),
                );
            }
            if dim == 3 && bound > up.min(vehicle::G) {
                self.warn(
                    span.clone(),
                    format!("{what} = {bound} m/s^2 is more than the vehicle can give vertically ({:.2} m/s^2 up, {:.2} down): a saturated climb or descent will not be flown as asked", up, vehicle::G),
                );
            }
        }
    }
}
