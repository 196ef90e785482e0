//! The object's resting pose on the table (§A): randomly rotated, dropped onto z = 0 and let
//! come to rest in rapier, as the grasping environment's reset does it, so grasps are
//! synthesised for the poses the environment will show.

use nalgebra::{Isometry3, Quaternion, UnitQuaternion, convert};
use rand::Rng;
use serde::{Deserialize, Serialize};
use unidex_common::hand::HandModel;
use unidex_common::objects::PreparedObject;
use unidex_common::sim::{SimParams, SimState, Tabletop, drop_and_settle, uniform_rotation};

use crate::error::ProposerError;

/// How the object is dropped and settled. Defaults are the environment's (`EnvParams`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SettleParams {
    /// Height of the object's lowest point above the table when it is let go (m).
    /// Default 0.01.
    pub drop_height: f32,
    /// Most physics steps the object may take to come to rest. Default 600 (10 s at 60 Hz).
    pub max_steps: usize,
    /// The object's orientation at the drop as a quaternion `[w, x, y, z]`; `None` draws it
    /// uniformly at random. Default `None`.
    pub drop_rotation: Option<[f32; 4]>,
    /// The table world's physics. Default: `SimParams::default()`, the environment's.
    pub sim: SimParams,
}

impl Default for SettleParams {
    fn default() -> Self {
        Self { drop_height: 0.01, max_steps: 600, drop_rotation: None, sim: SimParams::default() }
    }
}

/// The pose (object frame → world) at which `object` comes to rest after a drop in the
/// orientation `params.drop_rotation`, or one drawn from `rng`. The hand is built in the world
/// (the simulator always has one) but parked half a metre above the object.
pub fn settle(
    object: &PreparedObject,
    hand: &HandModel,
    params: &SettleParams,
    rng: &mut impl Rng,
) -> Result<Isometry3<f64>, ProposerError> {
    let mut run = || -> Result<Isometry3<f64>, ProposerError> {
        let rotation = match params.drop_rotation {
            Some([w, x, y, z]) => UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
            None => uniform_rotation(rng),
        };
        let mut world = Tabletop::new(hand, &object.pieces, &params.sim)?;
        drop_and_settle(&mut world, &object.mesh, rotation, params.drop_height, params.max_steps)?;
        let mut state = SimState::default();
        world.state(&mut state);
        Ok(convert(state.object))
    };
    run().map_err(|e| e.with_object(&object.id))
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::synth::test_support::prepared_box;

    #[test]
    fn defaults_are_the_environments() {
        let p = SettleParams::default();
        assert_eq!((p.drop_height, p.max_steps, p.drop_rotation), (0.01, 600, None));
        assert_eq!(p.sim, SimParams::default());
    }

    /// A box dropped in a random orientation ends on one face: its lowest corner on the table
    /// and its pose the same for the same seed.
    #[test]
    fn a_dropped_box_rests_on_the_table_and_the_seed_decides_how() {
        let object = prepared_box([0.03, 0.025, 0.02]);
        let hand = HandModel::shadow_hand();
        let params = SettleParams::default();
        let pose = settle(&object, &hand, &params, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
        let low =
            object.mesh.vertices.iter().map(|v| (pose * v.cast::<f64>()).z).fold(f64::INFINITY, f64::min);
        assert!(low.abs() < 2e-3, "lowest point at z = {low}");
        // On a face: one of the box's axes is vertical.
        let vertical =
            (0..3).map(|k| (pose.rotation * nalgebra::Vector3::ith(k, 1.0)).z.abs()).fold(0.0, f64::max);
        assert!(vertical > 0.99, "no axis is vertical: {vertical}");
        let again = settle(&object, &hand, &params, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
        assert_eq!(pose, again);
    }
}
