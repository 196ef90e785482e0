//! The grasping environment of §B.2 / §C.1 on top of [`unidex_common::sim`]: episodes, observations,
//! rewards and state canonicalisation, one at a time or N in parallel.
//!
//! | file | concept |
//! |---|---|
//! | `params.rs` | [`EnvParams`]: the task's numbers |
//! | `hand_setup.rs` | [`HandSetup`]: hand, actuation, kinematics, observation layout |
//! | `finger_actions.rs` | [`FingerActions`]: finger actions → joint targets |
//! | `curriculum.rs` | [`StartCurriculum`], [`Frontier`]: start distances that grow with success |
//! | `object_pool.rs` | [`ObjectPool`]: the prepared objects resets draw from |
//! | `canonical.rs` | [`YawFrame`]: state canonicalisation about z |
//! | `grasp_env.rs` | [`GraspEnv`]: one environment's reset (a random object, or a [`PlacedGoal`]'s) and step |
//! | `vec_env.rs` | [`VecEnv`]: N environments, flat arrays, auto-reset |
//! | `scripted.rs` | [`ScriptedGrasp`]: approach, close (with a squeeze past the goal), lift — the proof the physics can grasp; [`GraspTrace`]: where it moved the object |
//! | `error.rs` | [`EnvError`] |
//!
//! The observation layout and reward definitions themselves live in `unidex_common::env`, so
//! the learner reads the same definitions the actors write.

mod canonical;
mod curriculum;
mod error;
mod finger_actions;
mod grasp_env;
mod hand_setup;
mod object_pool;
mod params;
mod scripted;
mod vec_env;

pub use canonical::YawFrame;
pub use curriculum::{Frontier, StartCurriculum};
pub use error::EnvError;
pub use finger_actions::{FingerActions, Reach};
pub use grasp_env::{EnvCounters, EpisodeOrigin, GraspEnv, PlacedGoal, StepOutcome};
pub use hand_setup::HandSetup;
pub use object_pool::ObjectPool;
pub use params::{Approach, DefaultGoal, EnvParams};
pub use scripted::{GraspTrace, REPLAY_DISTAL_SQUEEZE, REPLAY_STIFFENING, ScriptedGrasp};
pub use vec_env::{StepTrace, VecEnv};
