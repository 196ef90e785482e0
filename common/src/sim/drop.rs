//! [`drop_and_settle`]: an object let go just above the table and left to come to rest — how
//! every episode begins, and how grasp synthesis finds the poses the episodes will show.

use crate::objects::Mesh;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use rand::Rng;

use super::{SimError, Tabletop};

/// A rotation drawn uniformly from SO(3) (Shoemake's subgroup method).
pub fn uniform_rotation(rng: &mut impl Rng) -> UnitQuaternion<f32> {
    let (u1, u2, u3): (f32, f32, f32) = (rng.random(), rng.random(), rng.random());
    let tau = std::f32::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    UnitQuaternion::from_quaternion(Quaternion::new(
        b * (tau * u3).cos(),
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
    ))
}

/// Places the object `mesh` turned by `rotation` with its lowest point `drop_height` above the
/// table, the hand parked half a metre over it with its joints at zero, and steps the world
/// until the object rests (at most `max_steps`); read the result with [`Tabletop::state`].
pub fn drop_and_settle(
    world: &mut Tabletop,
    mesh: &Mesh,
    rotation: UnitQuaternion<f32>,
    drop_height: f32,
    max_steps: usize,
) -> Result<(), SimError> {
    let (low, high) = mesh
        .vertices
        .iter()
        .map(|v| (rotation * v).z)
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), z| (lo.min(z), hi.max(z)));
    let object = Isometry3::from_parts(Translation3::new(0.0, 0.0, drop_height - low), rotation);
    let parked = Isometry3::translation(0.0, 0.0, drop_height - low + high + 0.5);
    world.place(&object, &parked, &vec![0.0; world.dof()])?;
    world.settle(max_steps)?;
    Ok(())
}
