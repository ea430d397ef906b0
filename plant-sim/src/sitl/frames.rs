//! Between the swarm's world frame and what a MAVLink vehicle reports and takes: positions
//! and velocities (world ENU, x east, y north, z up, against the vehicle's local NED
//! relative to its origin), attitudes (body FLU to ENU against body FRD to NED), yaw
//! angles, and the geodetic position a GPS would report. Pure functions.
//!
//! With the vehicle's local NED origin at `o` (world ENU): `N = y - o_y`, `E = x - o_x`,
//! `D = -(z - o_z)` (docs/spec.md; the contract), and back.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3, Vector4};

/// A vehicle's local NED frame: where its origin sits in the world (ENU, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    /// the origin of the local NED frame in the world frame
    pub origin: Vector3<f64>,
}

impl LocalFrame {
    /// World point (ENU) to local NED.
    pub fn to_ned(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let d = p - self.origin;
        enu_to_ned(&d)
    }

    /// Local NED point to the world (ENU).
    pub fn to_world(&self, ned: &Vector3<f64>) -> Vector3<f64> {
        self.origin + ned_to_enu(ned)
    }
}

/// A vector (velocity, acceleration, offset) from ENU axes to NED axes.
pub fn enu_to_ned(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// A vector from NED axes to ENU axes (the same swap: the map is its own inverse).
pub fn ned_to_enu(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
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

/// ENU axes to NED axes.
fn ned_from_enu() -> Matrix3<f64> {
    Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
}

/// Body FRD axes to body FLU axes (x forward, y left/right, z up/down).
fn flu_from_frd() -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0))
}

/// The attitude as MAVLink reports it (`ATTITUDE_QUATERNION`: body FRD to NED, `w, x, y, z`)
/// from the model's (body FLU to ENU, scalar first as `vehicle::State::q` stores it).
pub fn attitude_ned_frd(q_enu_flu: &Vector4<f64>) -> [f64; 4] {
    let r = vehicle::quadrotor::rotation(q_enu_flu);
    let m = ned_from_enu() * r * flu_from_frd();
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    // one sign of the double cover, scalar part non-negative
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.w, s * q.i, s * q.j, s * q.k]
}

/// Body rates from the model's FLU axes to MAVLink's FRD axes.
pub fn rates_frd(w_flu: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(w_flu.x, -w_flu.y, -w_flu.z)
}

/// The world ENU yaw (heading of body x) of the model's attitude.
pub fn yaw_enu(q_enu_flu: &Vector4<f64>) -> f64 {
    let r = vehicle::quadrotor::rotation(q_enu_flu);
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

    #[test]
    fn positions_map_as_the_contract_says_and_back() {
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
        let a = attitude_ned_frd(&q);
        for (x, y) in a.iter().zip([1.0, 0.0, 0.0, 0.0]) {
            assert!((x - y).abs() < 1e-12, "{a:?}");
        }
        assert!(yaw_enu_to_ned(yaw_enu(&q)).abs() < 1e-12);
        // facing east: NED yaw +90 degrees, a rotation about NED z (down) by +pi/2
        let a = attitude_ned_frd(&level(0.0));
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
        let a = attitude_ned_frd(&Vector4::new(q.w, q.i, q.j, q.k));
        let back =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(a[0], a[1], a[2], a[3]));
        let (roll, pitch, yaw) = back.euler_angles();
        assert!((roll - r).abs() < 1e-12, "{roll}");
        assert!((pitch + p).abs() < 1e-12, "{pitch}");
        assert!(yaw.abs() < 1e-12, "{yaw}");
        assert_eq!(
            rates_frd(&Vector3::new(1.0, 2.0, 3.0)),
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
