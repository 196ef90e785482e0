//! Training the proposal models on synthesis datasets.
//!
//! - [`data`]: [`TrainingSet`] — the valid grasps of one or more dataset directories, each
//!   object's scene cloud (object and table) with its PointNet++ grouping, a held-out part.
//! - [`run`]: [`train`] — the loop every model shares through [`Trainable`] (Adam with L2
//!   weight decay, the learning rate halved on a schedule, random yaw), its checkpoints and
//!   resume, the held-out log-likelihood.

pub mod data;
pub mod run;

pub use data::{Batch, Example, Scene, SceneParams, TrainingSet};
pub use run::{TrainObserver, TrainParams, TrainReport, Trainable, load, train};
