//! The swarm's world frame and a vehicle's own frames, and the conversions between them:
//! written once for both ends of a vehicle link, the ground's (`vehicle-plant`, which reads
//! what a vehicle reports and sends it setpoints) and the simulated vehicle's
//! (`vehicle-sim`, which reports and takes them as an autopilot does).
//!
//! The swarm flies in one world frame, ENU (x east, y north, z up, metres), that every
//! agent and the record share. A MAVLink vehicle speaks its local NED frame (x north,
//! y east, z down) about its own origin, which sits at `origin` in the world frame
//! (`MavVehicle::origin` of the graph file), so that vehicles powered on at different
//! places share the swarm's frame:
//! `N = y - oy`, `E = x - ox`, `D = -(z - oz)`.
//!
//! Attitudes differ twice: `ATTITUDE_QUATERNION` rotates the body frame FRD (forward,
//! right, down) into local NED, while the swarm's [`crate::State::q`] rotates body FLU
//! (forward, left, up) into world ENU. Both frame changes are half-turns: NED to ENU
//! about the axis (1, 1, 0)/sqrt 2 (it swaps x and y and negates z), FLU to FRD about x
//! (it negates y and z). Body rates follow the body frame: FRD `(p, q, r)` is FLU
//! `(p, -q, -r)`. Yaw angles: NED yaw is 0 north and grows clockwise seen from above, ENU
//! yaw 0 east and counter-clockwise. A GPS position is the world point on a flat Earth
//! about a geodetic reference ([`Geodetic`]).
//!
//! Pure functions, no state.

use nalgebra::{Quaternion, UnitQuaternion, Vector3, Vector4};

/// A world-frame position (ENU, m) in the local NED frame whose origin sits at `origin`.
pub fn world_to_ned(p: &Vector3<f64>, origin: &Vector3<f64>) -> Vector3<f64> {
    let d = p - origin;
    Vector3::new(d.y, d.x, -d.z)
}

/// A local NED position (m) about `origin` in the world frame (ENU).
pub fn ned_to_world(ned: &Vector3<f64>, origin: &Vector3<f64>) -> Vector3<f64> {
    origin + Vector3::new(ned.y, ned.x, -ned.z)
}

/// A world-frame vector (velocity, acceleration) in NED axes: the origin does not enter.
pub fn vector_world_to_ned(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// A NED vector (velocity, acceleration) in world-frame (ENU) axes.
pub fn vector_ned_to_world(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// For each world (ENU) axis, the NED axis it is and its sign: world x is E
/// (NED axis 1), y is N (0), z is -D (2). The same map as [`vector_ned_to_world`], by
/// axis, for a setpoint whose axes are each given or left out (a MAVLink type mask).
pub const WORLD_AXIS_FROM_NED: [(usize, f64); 3] = [(1, 1.0), (0, 1.0), (2, -1.0)];

/// The world (ENU) yaw rate of a NED yaw rate: NED yaw grows clockwise seen from above,
/// ENU yaw counter-clockwise ([`yaw_ned_to_enu`]'s derivative).
pub fn yaw_rate_ned_to_enu(rate_ned: f64) -> f64 {
    -rate_ned
}

/// The half-turn that takes NED coordinates to ENU ones (`R_enu_ned`).
fn enu_from_ned() -> UnitQuaternion<f64> {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, h, h, 0.0))
}

/// The half-turn about x that takes FLU coordinates to FRD ones (`R_frd_flu`; its own
/// inverse).
fn frd_from_flu() -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, 1.0, 0.0, 0.0))
}

/// `ATTITUDE_QUATERNION`'s `q1..q4` (`w, x, y, z`, body FRD to local NED) as the swarm's
/// attitude (`qw, qx, qy, qz`, body FLU to world ENU), normalised, scalar part not
/// negative. A quaternion of zero length (a vehicle without attitude) gives level.
pub fn attitude_ned_to_world(q: &Vector4<f64>) -> Vector4<f64> {
    let raw = Quaternion::new(q[0], q[1], q[2], q[3]);
    if degenerate(&raw) {
        return Vector4::new(1.0, 0.0, 0.0, 0.0);
    }
    let ned_frd = UnitQuaternion::from_quaternion(raw);
    canonical(enu_from_ned() * ned_frd * frd_from_flu())
}

/// The inverse of [`attitude_ned_to_world`]: the swarm's attitude as
/// `ATTITUDE_QUATERNION`'s (`w, x, y, z`, body FRD to local NED).
pub fn attitude_world_to_ned(q: &Vector4<f64>) -> Vector4<f64> {
    let raw = Quaternion::new(q[0], q[1], q[2], q[3]);
    if degenerate(&raw) {
        return canonical(enu_from_ned().inverse() * frd_from_flu());
    }
    let enu_flu = UnitQuaternion::from_quaternion(raw);
    canonical(enu_from_ned().inverse() * enu_flu * frd_from_flu().inverse())
}

/// Body rates FRD (`rollspeed, pitchspeed, yawspeed`) as FLU ones; the map is its own
/// inverse, so it also takes FLU rates to FRD ones (what a vehicle reports).
pub fn rates_frd_to_flu(w: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(w.x, -w.y, -w.z)
}

/// Body rates FLU (the model's) as FRD ones (what a vehicle reports): the same map as
/// [`rates_frd_to_flu`], named for the way a simulated vehicle uses it.
pub fn rates_flu_to_frd(w: &Vector3<f64>) -> Vector3<f64> {
    rates_frd_to_flu(w)
}

/// A quaternion of (nearly) zero length, or not a number: no attitude at all.
fn degenerate(q: &Quaternion<f64>) -> bool {
    let n = q.norm();
    n.is_nan() || n <= 1e-9
}

/// `q` as `(w, x, y, z)` with `w >= 0` (`q` and `-q` are the same rotation).
fn canonical(q: UnitQuaternion<f64>) -> Vector4<f64> {
    let q = q.into_inner();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    Vector4::new(s * q.w, s * q.i, s * q.j, s * q.k)
}

/// A vehicle's local NED frame: where its origin sits in the world (ENU, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    /// the origin of the local NED frame in the world frame
    pub origin: Vector3<f64>,
}

impl LocalFrame {
    /// World point (ENU) to local NED ([`world_to_ned`]).
    pub fn to_ned(&self, p: &Vector3<f64>) -> Vector3<f64> {
        world_to_ned(p, &self.origin)
    }

    /// Local NED point to the world (ENU) ([`ned_to_world`]).
    pub fn to_world(&self, ned: &Vector3<f64>) -> Vector3<f64> {
        ned_to_world(ned, &self.origin)
    }
}

/// The world ENU yaw of a NED yaw: NED yaw is 0 north and grows clockwise seen from
/// above; ENU yaw is 0 east and grows counter-clockwise: `psi_enu = pi/2 - psi_ned`.
pub fn yaw_ned_to_enu(yaw_ned: f64) -> f64 {
    wrap_pi(std::f64::consts::FRAC_PI_2 - yaw_ned)
}

/// The inverse of [`yaw_ned_to_enu`].
pub fn yaw_enu_to_ned(yaw_enu: f64) -> f64 {
    wrap_pi(std::f64::consts::FRAC_PI_2 - yaw_enu)
}

/// An angle into (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut x = a % two_pi;
    if x <= -std::f64::consts::PI {
        x += two_pi;
    } else if x > std::f64::consts::PI {
        x -= two_pi;
    }
    x
}

/// The world ENU yaw (heading of body x) of the model's attitude.
pub fn yaw_enu(q_enu_flu: &Vector4<f64>) -> f64 {
    let r = crate::quadrotor::rotation(q_enu_flu);
    r[(1, 0)].atan2(r[(0, 0)])
}

/// A level attitude (scalar first, body FLU to ENU) with body x at world ENU yaw `yaw`.
pub fn level(yaw_enu: f64) -> Vector4<f64> {
    Vector4::new((yaw_enu / 2.0).cos(), 0.0, 0.0, (yaw_enu / 2.0).sin())
}

/// Where the world's ENU origin sits on the Earth: the geodetic reference of every
/// vehicle's `GLOBAL_POSITION_INT` and `HOME_POSITION`. PX4 SITL's default home
/// (Zurich), so that a map in a ground station shows the vehicles where PX4's own
/// simulations put them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// latitude of the world origin (degrees)
    pub lat: f64,
    /// longitude of the world origin (degrees)
    pub lon: f64,
    /// altitude of the world origin above mean sea level (m)
    pub alt: f64,
}

impl Default for Geodetic {
    fn default() -> Self {
        Self {
            lat: 47.397742,
            lon: 8.545594,
            alt: 488.0,
        }
    }
}

/// The Earth's radius of the flat-Earth approximation (m): over the few hundred metres a
/// swarm spans, the error is far below a GPS's.
const EARTH_RADIUS: f64 = 6_378_137.0;

impl Geodetic {
    /// The latitude, longitude (degrees) and altitude AMSL (m) of world point `p` (ENU).
    pub fn of(&self, p: &Vector3<f64>) -> (f64, f64, f64) {
        let lat = self.lat + (p.y / EARTH_RADIUS).to_degrees();
        let lon = self.lon + (p.x / (EARTH_RADIUS * self.lat.to_radians().cos())).to_degrees();
        (lat, lon, self.alt + p.z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadrotor::rotation;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn the_axis_table_is_the_vector_map() {
        let ned = Vector3::new(1.0, 2.0, 3.0);
        let by_axis = Vector3::from_fn(|r, _| {
            let (k, sign) = WORLD_AXIS_FROM_NED[r];
            sign * ned[k]
        });
        assert_eq!(by_axis, vector_ned_to_world(&ned));
        // the yaw rate is the yaw's derivative
        let (y, h) = (0.3, 1e-6);
        let d = (yaw_ned_to_enu(y + h) - yaw_ned_to_enu(y)) / h;
        assert!((d - yaw_rate_ned_to_enu(1.0)).abs() < 1e-6, "{d}");
    }

    fn close(a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        (a - b).norm() < 1e-12
    }

    /// NED quaternion of a yaw `psi` about NED down (heading from north towards east).
    fn ned_yaw(psi: f64) -> Vector4<f64> {
        Vector4::new((psi / 2.0).cos(), 0.0, 0.0, (psi / 2.0).sin())
    }

    #[test]
    fn positions_map_by_the_origin_and_axes_and_back() {
        let origin = Vector3::new(1.0, -2.0, 0.5);
        let p = Vector3::new(3.0, 4.0, 1.5);
        let ned = world_to_ned(&p, &origin);
        // N = y - oy, E = x - ox, D = -(z - oz)
        assert_eq!(ned, Vector3::new(6.0, 2.0, -1.0));
        assert!(close(&ned_to_world(&ned, &origin), &p));
    }

    #[test]
    fn velocities_swap_north_and_east_and_negate_up() {
        let v = Vector3::new(0.1, 0.2, 0.3);
        assert_eq!(vector_world_to_ned(&v), Vector3::new(0.2, 0.1, -0.3));
        assert!(close(&vector_ned_to_world(&vector_world_to_ned(&v)), &v));
    }

    #[test]
    fn a_vehicle_heading_east_in_ned_is_level_and_unturned_in_enu() {
        // NED yaw 90 deg: nose east, which is the world's x axis, ENU yaw 0
        let q = attitude_ned_to_world(&ned_yaw(FRAC_PI_2));
        assert!((q - Vector4::new(1.0, 0.0, 0.0, 0.0)).norm() < 1e-12, "{q}");
    }

    #[test]
    fn a_vehicle_heading_north_faces_world_y_with_body_up_along_world_z() {
        let r = rotation(&attitude_ned_to_world(&ned_yaw(0.0)));
        // body forward (FLU x) along world north (y), body up (FLU z) along world up
        assert!(close(&(r * Vector3::x()), &Vector3::y()));
        assert!(close(&(r * Vector3::z()), &Vector3::z()));
        // body left (FLU y) along world west (-x)
        assert!(close(&(r * Vector3::y()), &-Vector3::x()));
    }

    #[test]
    fn a_roll_to_the_right_in_frd_lowers_the_right_side_in_enu() {
        // NED yaw 90 (nose east) then roll +30 deg about FRD x: right wing down
        let roll = 30f64.to_radians();
        let yaw = UnitQuaternion::from_quaternion(Quaternion::new(
            (FRAC_PI_2 / 2.0).cos(),
            0.0,
            0.0,
            (FRAC_PI_2 / 2.0).sin(),
        ));
        let r = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll);
        let q = (yaw * r).into_inner();
        let world = rotation(&attitude_ned_to_world(&Vector4::new(q.w, q.i, q.j, q.k)));
        // nose east: body right (FLU -y) points south and down
        let right = world * -Vector3::y();
        assert!(right.z < 0.0 && right.y < 0.0, "{right}");
        assert!((right.z + roll.sin()).abs() < 1e-12);
    }

    #[test]
    fn attitudes_round_trip_both_ways() {
        for (w, x, y, z) in [
            (1.0, 0.0, 0.0, 0.0),
            (0.3, -0.5, 0.7, 0.1),
            (-0.2, 0.4, 0.1, -0.9),
            (0.0, 0.0, 0.0, 1.0),
        ] {
            let q = Vector4::new(w, x, y, z).normalize();
            let back = attitude_world_to_ned(&attitude_ned_to_world(&q));
            let same = (back - q).norm() < 1e-12 || (back + q).norm() < 1e-12;
            assert!(same, "{q} -> {back}");
            let r_ned = rotation(&q);
            let r_world = rotation(&attitude_ned_to_world(&q));
            // the same physical rotation: a body vector taken through either path agrees
            let body_frd = Vector3::new(0.3, -0.4, 0.5);
            let body_flu = Vector3::new(body_frd.x, -body_frd.y, -body_frd.z);
            let via_ned = vector_ned_to_world(&(r_ned * body_frd));
            assert!(close(&via_ned, &(r_world * body_flu)));
        }
    }

    #[test]
    fn a_zero_quaternion_reads_as_level() {
        assert_eq!(
            attitude_ned_to_world(&Vector4::zeros()),
            Vector4::new(1.0, 0.0, 0.0, 0.0)
        );
    }

    #[test]
    fn body_rates_negate_pitch_and_yaw() {
        let w = Vector3::new(0.1, 0.2, -0.3);
        assert_eq!(rates_frd_to_flu(&w), Vector3::new(0.1, -0.2, 0.3));
        assert_eq!(rates_frd_to_flu(&rates_frd_to_flu(&w)), w);
    }

    #[test]
    fn a_local_frame_maps_as_the_contract_says_and_back() {
        let f = LocalFrame {
            origin: Vector3::new(1.0, 2.0, 0.5),
        };
        let p = Vector3::new(3.0, -1.0, 2.0);
        let ned = f.to_ned(&p);
        // N = y - oy, E = x - ox, D = -(z - oz)
        assert_eq!(ned, Vector3::new(-3.0, 2.0, -1.5));
        assert_eq!(f.to_world(&ned), p);
    }

    #[test]
    fn a_vehicle_facing_north_is_at_ned_yaw_zero_and_its_attitude_is_the_identity() {
        let q = level(std::f64::consts::FRAC_PI_2);
        let a = attitude_world_to_ned(&q);
        for (x, y) in a.iter().zip([1.0, 0.0, 0.0, 0.0]) {
            assert!((x - y).abs() < 1e-12, "{a:?}");
        }
        assert!(yaw_enu_to_ned(yaw_enu(&q)).abs() < 1e-12);
        // facing east: NED yaw +90 degrees, a rotation about NED z (down) by +pi/2
        let a = attitude_world_to_ned(&level(0.0));
        let h = std::f64::consts::FRAC_PI_4;
        for (x, y) in a.iter().zip([h.cos(), 0.0, 0.0, h.sin()]) {
            assert!((x - y).abs() < 1e-12, "{a:?}");
        }
        assert!((yaw_ned_to_enu(std::f64::consts::FRAC_PI_2)).abs() < 1e-12);
    }

    #[test]
    fn roll_keeps_its_sign_and_pitch_and_yaw_flip_between_flu_enu_and_frd_ned() {
        // facing north, pitched by p and rolled by r about the FLU axes: about FRD's, the
        // roll is the same (x is forward in both) and the pitch the opposite (y flips)
        let (r, p) = (0.2_f64, 0.1_f64);
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), p)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), r);
        let a = attitude_world_to_ned(&Vector4::new(q.w, q.i, q.j, q.k));
        let back =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(a[0], a[1], a[2], a[3]));
        let (roll, pitch, yaw) = back.euler_angles();
        assert!((roll - r).abs() < 1e-12, "{roll}");
        assert!((pitch + p).abs() < 1e-12, "{pitch}");
        assert!(yaw.abs() < 1e-12, "{yaw}");
        assert_eq!(
            rates_frd_to_flu(&Vector3::new(1.0, 2.0, 3.0)),
            Vector3::new(1.0, -2.0, -3.0)
        );
    }

    #[test]
    fn a_metre_north_is_a_metre_of_latitude() {
        let g = Geodetic::default();
        let (lat, lon, alt) = g.of(&Vector3::new(0.0, 1.0, 2.0));
        let metres = (lat - g.lat).to_radians() * EARTH_RADIUS;
        assert!((metres - 1.0).abs() < 1e-9);
        assert_eq!(lon, g.lon);
        assert_eq!(alt, g.alt + 2.0);
    }

    #[test]
    fn angles_wrap_into_a_half_open_circle() {
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_pi(-std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert_eq!(wrap_pi(0.5), 0.5);
    }
}
