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
