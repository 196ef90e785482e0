//! PointNet (Qi et al. 2017): one shared MLP on every point's coordinates, max-pooled to a
//! feature per cloud. GraspGlow's context encoder.

use candle_core::Tensor;
use nalgebra::Point3;
use rand::Rng;

use super::pointnet2::stack;
use super::{Mlp, Params};
use crate::ProposerError;

/// A shared MLP `3 → widths…` with ReLUs, and a max over the points.
#[derive(Clone, Debug)]
pub struct PointNet {
    mlp: Mlp,
    feature: usize,
}

impl PointNet {
    /// Registers the MLP under `{prefix}.mlp`.
    pub fn new(
        store: &mut Params,
        prefix: &str,
        widths: &[usize],
        rng: &mut impl Rng,
    ) -> Result<Self, ProposerError> {
        let Some(&feature) = widths.last() else {
            return Err(ProposerError::InvalidParams {
                what: "pointnet",
                problem: "needs at least one width".into(),
            });
        };
        let dims: Vec<usize> = std::iter::once(3).chain(widths.iter().copied()).collect();
        Ok(Self { mlp: Mlp::new(store, &format!("{prefix}.mlp"), &dims, true, rng)?, feature })
    }

    /// One feature per cloud, `[B, feature]`; the clouds have equal sizes.
    pub fn forward(&self, clouds: &[Vec<Point3<f32>>]) -> Result<Tensor, ProposerError> {
        let points = clouds.first().map_or(0, Vec::len);
        let out = self.mlp.forward(&stack(clouds)?)?;
        Ok(out.reshape((clouds.len(), points, self.feature))?.max(1)?)
    }
}
