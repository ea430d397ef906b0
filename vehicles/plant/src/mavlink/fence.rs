//! The fence (`[mavlink] fence`): the box of the world frame that no setpoint sent to a
//! vehicle ever leaves. What goes out is decided here, once, for every setpoint: a setpoint
//! that aims outside the box is not sent, a hold where the vehicle is goes instead (the
//! vehicle's position brought into the box, so that the hold itself is inside), and the
//! caller is told so (the `fence_hold` event).
//!
//! Where a setpoint aims: its position on each axis that has one, and on an axis without
//! (`feedback = "measured"`: acceleration alone) the vehicle's own position, since that is
//! where an acceleration setpoint takes it from. An acceleration that carries a vehicle
//! out of the box is therefore caught at the first setpoint after it has left.
//!
//! Pure functions.

use nalgebra::Vector3;
use topology::Fence;

use crate::mavlink::setpoint::Target;

/// A setpoint the fence stopped: where it aimed and where the vehicle holds instead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Breach {
    /// the point the setpoint aimed at (world frame)
    pub aim: Vector3<f64>,
    /// the hold sent instead: the vehicle's position brought into the box
    pub hold: Vector3<f64>,
}

impl Breach {
    /// The event's detail: both points and the box.
    pub fn describe(&self, fence: &Fence) -> String {
        format!(
            "setpoint ({:.3}, {:.3}, {:.3}) outside the fence {:?}..{:?}: holding at ({:.3}, {:.3}, {:.3})",
            self.aim.x,
            self.aim.y,
            self.aim.z,
            fence.min,
            fence.max,
            self.hold.x,
            self.hold.y,
            self.hold.z
        )
    }
}

/// Where `target` takes a vehicle that is at `position`: its position where it has one,
/// the vehicle's elsewhere.
pub fn aim(target: &Target, position: &Vector3<f64>) -> Vector3<f64> {
    let p = target.position();
    Vector3::from_fn(|r, _| p[r].unwrap_or(position[r]))
}

/// The point of the box nearest to `p`.
pub fn clamp(fence: &Fence, p: &Vector3<f64>) -> Vector3<f64> {
    Vector3::from_fn(|r, _| p[r].clamp(fence.min[r], fence.max[r]))
}

/// Whether `target`, sent to a vehicle at `position`, stays in the box.
pub fn allows(fence: &Fence, target: &Target, position: &Vector3<f64>) -> bool {
    let a = aim(target, position);
    fence.contains(&[a.x, a.y, a.z])
}

/// What goes out instead of `target` to a vehicle at `position`: `target` itself when it
/// stays in the box, else a hold at the vehicle's position brought into the box, with the
/// [`Breach`] that says so.
pub fn guard(fence: &Fence, target: Target, position: &Vector3<f64>) -> (Target, Option<Breach>) {
    if allows(fence, &target, position) {
        return (target, None);
    }
    let hold = clamp(fence, position);
    let breach = Breach {
        aim: aim(&target, position),
        hold,
    };
    (Target::Hold(hold), Some(breach))
}

#[cfg(test)]
mod tests {
    use super::*;
    use vehicle::Setpoint;

    const FENCE: Fence = Fence {
        min: [-5.0, -5.0, 0.0],
        max: [5.0, 5.0, 2.5],
    };

    #[test]
    fn a_setpoint_inside_goes_out_as_it_is() {
        let t = Target::Track(Setpoint::full(
            Vector3::new(4.9, -5.0, 2.5),
            Vector3::zeros(),
            Vector3::zeros(),
        ));
        let (out, breach) = guard(&FENCE, t, &Vector3::zeros());
        assert_eq!(out, t);
        assert!(breach.is_none());
    }

    #[test]
    fn a_setpoint_outside_becomes_a_hold_where_the_vehicle_is() {
        let t = Target::Track(Setpoint::full(
            Vector3::new(5.1, 0.0, 1.0),
            Vector3::zeros(),
            Vector3::zeros(),
        ));
        let at = Vector3::new(4.8, 0.2, 1.0);
        let (out, breach) = guard(&FENCE, t, &at);
        assert_eq!(out, Target::Hold(at));
        let b = breach.unwrap();
        assert_eq!(b.aim, Vector3::new(5.1, 0.0, 1.0));
        assert!(b.describe(&FENCE).contains("outside the fence"));
    }

    #[test]
    fn the_hold_of_a_vehicle_outside_the_box_is_brought_inside() {
        let at = Vector3::new(6.0, -7.0, -0.01);
        let (out, _) = guard(&FENCE, Target::Hold(at), &at);
        assert_eq!(out, Target::Hold(Vector3::new(5.0, -5.0, 0.0)));
        assert!(allows(&FENCE, &out, &at));
    }

    #[test]
    fn an_acceleration_setpoint_aims_where_the_vehicle_is_on_its_free_axes() {
        let sp = Setpoint {
            p: [None, None, Some(1.0)],
            v: [None, None, Some(0.0)],
            a: Vector3::new(3.0, 0.0, 0.0),
            yaw: 0.0,
            yaw_rate: 0.0,
        };
        let t = Target::Track(sp);
        assert!(allows(&FENCE, &t, &Vector3::new(4.0, 0.0, 1.0)));
        let (out, breach) = guard(&FENCE, t, &Vector3::new(5.2, 0.0, 1.0));
        assert_eq!(breach.unwrap().aim, Vector3::new(5.2, 0.0, 1.0));
        assert_eq!(out, Target::Hold(Vector3::new(5.0, 0.0, 1.0)));
    }
}
