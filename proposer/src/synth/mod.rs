//! Grasp dataset synthesis (§A): the tabletop scene, the energy of eq. 1 and its gradient,
//! annealing, validation in rapier, Q1, and the dataset files. Each module has one job:
//!
//! | module | concept |
//! |---|---|
//! | [`state`] | [`HandState`] (root pose + joints) and [`Tangent`] vectors (gradients, steps) |
//! | [`chain`] | f64 kinematics and the Jacobian transpose ([`HandChain`], [`LinkForces`]) |
//! | [`coupling`] | [`Coupling`]: J0 follows J1 in every grasp, its gradient folded into J1 |
//! | [`hand`] | [`SynthHand`]: the hand's contact pool, keypoints and per-link primitives |
//! | [`object`] | [`SceneObject`]: the settled object's signed distance and surface points |
//! | [`settle`] | [`settle()`](settle::settle): the object dropped and come to rest in rapier, [`SettleParams`] |
//! | [`energy`] | [`Energy`]: eq. 1's six terms, E_hpen and their gradient, [`EnergyWeights`] |
//! | [`init`] | [`Initializer`]: starting grasps above the object, [`InitParams`] |
//! | [`anneal`] | [`Annealer`]: RMSProp steps with Metropolis acceptance, [`AnnealParams`] |
//! | [`validate`] | [`Validator`]: the reference's validation in rapier (a press, six gravity runs, still touching), the held figure beside it, [`ValidateParams`] |
//! | [`synthesizer`] | [`Synthesizer`]: settle → initialise → anneal → validate → Q1 for one object, [`SynthParams`] |
//! | [`presets`] | the named [`SynthParams`]: `paper` (§A as written) and `enveloping` |
//! | [`dataset`] | [`ObjectGrasps`]: one `.safetensors` file per object, the directory's manifest |
//! | [`run`] | [`synthesize_into`]: a dataset directory filled resumably |
//!
//! ```
//! use nalgebra::{Isometry3, Translation3};
//! use unidex_common::objects::{Category, SamplingParams, canonicalize, sample_surface};
//! use unidex_proposer::synth::{AnnealParams, Annealer, Energy, EnergyWeights, InitParams, Initializer,
//!     SceneObject, SynthHand};
//!
//! let mesh = canonicalize(&Category::Box.generate(0, 0)?)?.scaled(0.08);
//! let cloud = sample_surface(&mesh, &SamplingParams { points: 256, ..Default::default() }, 0)?;
//! // Settled on the table: the lowest vertex at z = 0.
//! let lift = -mesh.vertices.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
//! let object = SceneObject::new(&mesh, &cloud, Translation3::new(0.0, 0.0, f64::from(lift)).into())?;
//! let hand = SynthHand::shadow_hand()?;
//! let energy = Energy::new(&hand, &object, EnergyWeights::default());
//! let annealer = Annealer::new(AnnealParams { steps: 20, ..Default::default() });
//! let init = Initializer::new(&hand, InitParams::default())?;
//! let mut grasps = annealer.start(&energy, &init, 7, 0..2)?;
//! annealer.finish(&energy, &mut grasps)?;
//! assert!(grasps.iter().all(|g| g.steps == 20 && g.energy.is_finite()));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod anneal;
pub mod chain;
pub mod coupling;
pub mod dataset;
pub mod energy;
pub mod hand;
pub mod init;
pub mod object;
pub mod presets;
pub mod run;
pub mod settle;
pub mod state;
pub mod synthesizer;
#[cfg(test)]
mod test_support;
pub mod validate;

pub use anneal::{AnnealParams, Annealer, Grasp};
pub use chain::{HandChain, LinkForces};
pub use coupling::Coupling;
pub use dataset::{DatasetManifest, GraspRecord, ManifestObject, ObjectGrasps};
pub use energy::{Energy, EnergyTerms, EnergyWeights, Workspace};
pub use hand::SynthHand;
pub use init::{InitParams, Initializer};
pub use object::{ContactNormal, SceneObject, SurfaceDistance};
pub use run::{ObjectOutcome, SynthObserver, synthesize_into};
pub use settle::SettleParams;
pub use state::{HandState, Tangent};
pub use synthesizer::{SynthParams, SynthProgress, Synthesizer};
pub use validate::{GRAVITY_DIRECTIONS, GravityRun, ValidateParams, Validation, Validator};

// Batches run on rayon's pool: what they share must be Sync, what each job owns Send.
const _: () = {
    const fn send_sync<T: Send + Sync>() {}
    send_sync::<SynthHand>();
    send_sync::<SceneObject>();
    send_sync::<Energy<'static>>();
    send_sync::<Initializer>();
    send_sync::<Grasp>();
    send_sync::<Workspace>();
    send_sync::<Validator<'static>>();
    send_sync::<Synthesizer>();
};
