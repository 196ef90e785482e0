//! Recording episodes and re-simulating them: the environment side of `unidex_common::record`.
//!
//! | file | what |
//! |---|---|
//! | `recorder.rs` | [`EnvRecorder`]: a [`VecEnv`](crate::env::VecEnv)'s steps into an MCAP recording |
//! | `resimulate.rs` | [`resimulate`]: each recorded episode re-run from its origin and actions, compared bit for bit |
//! | `goal.rs` | [`goal_at`]: the hand as recorded at one step, taken as a goal grasp |

mod goal;
mod recorder;
mod resimulate;

pub use goal::goal_at;

pub use recorder::EnvRecorder;
pub use resimulate::{Mismatch, ResimError, Resimulation, env_setup, resimulate};

use unidex_common::env::RewardTerms;
use unidex_common::record::{Pose, StateRecord, Terms};

use crate::sim::SimState;

fn pose(iso: &nalgebra::Isometry3<f32>) -> Pose {
    let q = iso.rotation.quaternion();
    Pose { translation: iso.translation.vector.into(), rotation: [q.w, q.i, q.j, q.k] }
}

/// The inverse of [`pose`].
fn isometry(p: &Pose) -> nalgebra::Isometry3<f32> {
    use nalgebra::{Quaternion, Translation3, UnitQuaternion};
    let [w, x, y, z] = p.rotation;
    nalgebra::Isometry3::from_parts(
        Translation3::from(p.translation),
        UnitQuaternion::new_unchecked(Quaternion::new(w, x, y, z)),
    )
}

/// A simulator state as recorded.
#[must_use]
pub fn state_record(s: &SimState) -> StateRecord {
    StateRecord {
        root: pose(&s.root),
        root_linvel: s.root_linvel.into(),
        root_angvel: s.root_angvel.into(),
        joints: s.joints.clone(),
        joint_vel: s.joint_vel.clone(),
        object: pose(&s.object),
        object_linvel: s.object_linvel.into(),
        object_angvel: s.object_angvel.into(),
    }
}

/// Reward terms as recorded.
#[must_use]
pub fn terms_record(t: &RewardTerms) -> Terms {
    Terms { goal: t.goal, reach: t.reach, lift: t.lift, moving: t.moving }
}
