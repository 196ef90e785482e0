//! State canonicalisation (§B.2): observations are rotated about the world z axis so that the
//! direction from the object to the goal hand has zero yaw, and the policy's root actions are
//! rotated back. One object–goal geometry then looks the same however the scene was yawed.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

/// The episode's yaw frame: `to_canonical` maps world vectors into the canonical frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct YawFrame {
    to_canonical: UnitQuaternion<f32>,
}

impl YawFrame {
    /// No rotation (canonicalisation off).
    pub fn identity() -> Self {
        Self { to_canonical: UnitQuaternion::identity() }
    }
}

impl Default for YawFrame {
    fn default() -> Self {
        Self::identity()
    }
}

impl YawFrame {
    /// The frame for an object at `object` and a goal hand root at `goal_root` (both world).
    /// When the goal is straight above the object, the goal palm's finger direction (+z of
    /// the palm frame) gives the yaw instead.
    pub fn new(object: &Isometry3<f32>, goal_root: &Isometry3<f32>) -> Self {
        let d = goal_root.translation.vector - object.translation.vector;
        let heading = if d.xy().norm() > 1e-3 { d } else { goal_root.rotation * Vector3::z() };
        let yaw = heading.y.atan2(heading.x);
        Self { to_canonical: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -yaw) }
    }

    /// A world vector in the canonical frame.
    pub fn vector(&self, v: &Vector3<f32>) -> Vector3<f32> {
        self.to_canonical * v
    }

    /// A world pose in the canonical frame.
    pub fn pose(&self, p: &Isometry3<f32>) -> Isometry3<f32> {
        Isometry3::from_parts(
            (self.to_canonical * p.translation.vector).into(),
            self.to_canonical * p.rotation,
        )
    }

    /// A canonical-frame vector (a root action's translation or rotation part) in the world.
    pub fn to_world(&self, v: &Vector3<f32>) -> Vector3<f32> {
        self.to_canonical.inverse() * v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_goal_direction_maps_to_zero_yaw_and_actions_map_back() {
        let object = Isometry3::translation(0.1, 0.2, 0.03);
        let goal = Isometry3::translation(0.1, 0.3, 0.1); // +y of the object
        let f = YawFrame::new(&object, &goal);
        let d = f.vector(&(goal.translation.vector - object.translation.vector));
        assert!(d.y.abs() < 1e-6 && d.x > 0.0, "{d:?}");
        let a = Vector3::new(0.3, -0.2, 0.5);
        assert!((f.to_world(&f.vector(&a)) - a).norm() < 1e-6);
        assert!((f.vector(&a).z - a.z).abs() < 1e-6, "z is untouched");
    }
}
