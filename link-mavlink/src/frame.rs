//! The swarm's world frame and a vehicle's own frames, and the conversions between them.
//!
//! The swarm flies in one world frame, ENU (x east, y north, z up, metres), that every
//! agent and the record share. A MAVLink vehicle speaks its local NED frame (x north,
//! y east, z down) about its own origin, which sits at `origin` in the world frame
//! (`MavVehicle::origin` of the graph file), so that vehicles powered on at different
//! places share the swarm's frame:
//! `N = y - oy`, `E = x - ox`, `D = -(z - oz)`.
//!
//! Attitudes differ twice: `ATTITUDE_QUATERNION` rotates the body frame FRD (forward,
//! right, down) into local NED, while the swarm's `vehicle::State::q` rotates body FLU
//! (forward, left, up) into world ENU. Both frame changes are half-turns: NED to ENU
//! about the axis (1, 1, 0)/sqrt 2 (it swaps x and y and negates z), FLU to FRD about x
//! (it negates y and z). Body rates follow the body frame: FRD `(p, q, r)` is FLU
//! `(p, -q, -r)`.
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
/// inverse.
pub fn rates_frd_to_flu(w: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(w.x, -w.y, -w.z)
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;
    use vehicle::quadrotor::rotation;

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
}
