//! Whole grasps for an object: GraspIPDF's rotations, then GraspGlow's translation and joints
//! for each — what `unidex proposer sample` prints and the goal queryable serves.

use std::path::Path;

use nalgebra::{Point3, Rotation3, Vector3};
use rand::Rng;

use crate::ProposerError;
use crate::glow::GraspGlow;
use crate::ipdf::GraspIpdf;
use crate::training::run::weights_file;
use crate::training::{Scene, Trainable, load};

/// One proposed grasp, in the table frame of the object's surface.
#[derive(Clone, Debug, PartialEq)]
pub struct Proposal {
    /// The hand root's rotation.
    pub rotation: Rotation3<f32>,
    /// The hand root's position (m).
    pub translation: Vector3<f32>,
    /// The joints (rad).
    pub joints: Vec<f32>,
    /// `log p(R, t, θ | X)`: GraspIPDF's and GraspGlow's log-probabilities summed.
    pub log_prob: f32,
}

/// The two trained models of a models directory.
#[derive(Debug)]
pub struct Proposer {
    ipdf: GraspIpdf,
    glow: GraspGlow,
}

impl Proposer {
    /// The two models together.
    #[must_use]
    pub fn new(ipdf: GraspIpdf, glow: GraspGlow) -> Self {
        Self { ipdf, glow }
    }

    /// Loads `ipdf.safetensors` and `glow.safetensors` from the models directory `dir`.
    pub fn load(dir: &Path) -> Result<Self, ProposerError> {
        Ok(Self {
            ipdf: load(&weights_file::<GraspIpdf>(dir))?,
            glow: load(&weights_file::<GraspGlow>(dir))?,
        })
    }

    /// `k` grasps for the object whose surface points (table frame) are `surface`.
    pub fn propose(
        &self,
        surface: &[Point3<f32>],
        k: usize,
        rng: &mut impl Rng,
    ) -> Result<Vec<Proposal>, ProposerError> {
        if k == 0 {
            return Ok(Vec::new());
        }
        let ipdf_shape = self.ipdf.shape();
        let scene = Scene::from_surface("query", surface, ipdf_shape.encoder.points, &ipdf_shape.scene)?;
        let features = self.ipdf.features(std::slice::from_ref(&scene.points))?;
        let draws = self.ipdf.sample(&features, k, rng)?.remove(0);
        let rotations: Vec<Rotation3<f32>> = draws.iter().map(|d| d.rotation).collect();
        let glow_shape = self.glow.shape();
        let glow_scene = Scene::from_surface("query", surface, glow_shape.points, &glow_shape.scene)?;
        let rest = self.glow.sample(&glow_scene.points, &rotations, rng)?;
        Ok(draws
            .iter()
            .zip(rest)
            .map(|(d, g)| Proposal {
                rotation: d.rotation,
                translation: g.translation + scene.centre,
                joints: g.joints,
                log_prob: d.log_prob + g.log_prob,
            })
            .collect())
    }
}
