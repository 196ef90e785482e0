//! GraspIPDF (UniDexGrasp §B.1; Murphy et al. 2021): an implicit density of the hand root's
//! rotation given the scene's point cloud. PointNet++ turns the cloud into one feature; an MLP
//! scores a rotation against it; the scores of many rotations, through a softmax, are the
//! density.
//!
//! - Query encoding: the rotation matrix flattened (row-major) and each entry `x` mapped to
//!   `sin(2^l x), cos(2^l x)` for `l < fourier_components`.
//! - Score: `relu(W_f f + W_q q + b)`, then the head's layers, then one output.
//! - Training: a softmax over `train_rotations` rotations, uniform ones with the true one
//!   last; the loss is the true one's negative log-probability.
//! - Density and sampling on the equivolumetric grid ([`crate::so3`]): `p(R | X) =
//!   softmax(score)_R · |grid| / π²`, so a uniform model has `log p = −ln π²` everywhere.

use candle_core::{D, Device, Tensor};
use nalgebra::{Point3, Rotation3};
use rand::Rng;
use rand::distr::Distribution;
use rand::distr::weighted::WeightedIndex;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::ProposerError;
use crate::net::{Linear, Mlp, Params, PointNet2, PointNet2Params};
use crate::preset::Preset;
use crate::so3::{SO3_VOLUME, equivolumetric_grid, uniform_rotation};
use crate::training::{Batch, SceneParams, Trainable};

/// GraspIPDF's shape and its training's rotation count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IpdfParams {
    /// The point-cloud encoder.
    pub encoder: PointNet2Params,
    /// Frequencies of the query encoding (1 in the reference: `sin x, cos x` of each entry).
    pub fourier_components: usize,
    /// Hidden widths of the scoring MLP (the reference: 256, 256, 256).
    pub head: Vec<usize>,
    /// Rotations in each training sample's softmax, the true one among them (4096).
    pub train_rotations: usize,
    /// Level of the grid sampled and evaluated on (2: 4608 rotations).
    pub grid_level: u32,
    /// How the scene cloud is made from the object and the table.
    pub scene: SceneParams,
}

impl IpdfParams {
    /// The reference's sizes (`../shared/SPEC.md`, "Reference settings").
    #[must_use]
    pub fn paper() -> Self {
        Self {
            encoder: PointNet2Params::paper(),
            fourier_components: 1,
            head: vec![256, 256, 256],
            train_rotations: 4096,
            grid_level: 2,
            scene: SceneParams::default(),
        }
    }

    /// The `cpu` encoder, the reference's scoring MLP, and a quarter of its training
    /// rotations.
    #[must_use]
    pub fn cpu() -> Self {
        Self { encoder: PointNet2Params::cpu(), train_rotations: 1024, ..Self::paper() }
    }

    /// A small model for tests.
    #[must_use]
    pub fn smoke() -> Self {
        Self {
            encoder: PointNet2Params::smoke(),
            fourier_components: 2,
            head: vec![64, 64],
            train_rotations: 256,
            grid_level: 2,
            scene: SceneParams::default(),
        }
    }

    /// The sizes of `preset`.
    #[must_use]
    pub fn preset(preset: Preset) -> Self {
        match preset {
            Preset::Paper => Self::paper(),
            Preset::Cpu => Self::cpu(),
            Preset::Smoke => Self::smoke(),
        }
    }

    fn query_width(&self) -> usize {
        18 * self.fourier_components
    }

    /// Refuses sizes the model cannot be built with, naming the field.
    pub fn check(&self) -> Result<(), ProposerError> {
        self.encoder.check()?;
        let bad = |what: &'static str, problem: &str| {
            Err(ProposerError::InvalidParams { what, problem: problem.into() })
        };
        if self.fourier_components == 0 {
            return bad("ipdf.fourier_components", "must be at least 1");
        }
        if self.head.is_empty() || self.head.contains(&0) {
            return bad("ipdf.head", "needs at least one width, none of them 0");
        }
        if self.train_rotations < 2 {
            return bad("ipdf.train_rotations", "needs the true rotation and at least one other");
        }
        if self.grid_level > 4 {
            return bad("ipdf.grid_level", "at most 4 (294 912 rotations)");
        }
        Ok(())
    }
}

/// One rotation drawn from the model, with its `log p(R | X)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Draw {
    /// The hand root's rotation.
    pub rotation: Rotation3<f32>,
    /// Its log-density under the model (on the grid's normalisation).
    pub log_prob: f32,
}

/// The model.
#[derive(Debug)]
pub struct GraspIpdf {
    params: IpdfParams,
    store: Params,
    encoder: PointNet2,
    feature_in: Linear,
    query_in: Linear,
    head: Mlp,
    grid: Vec<Rotation3<f32>>,
    grid_queries: Tensor,
}

impl GraspIpdf {
    /// A freshly initialised model (torch's default initialisation, drawn from `rng`).
    pub fn new(params: IpdfParams, rng: &mut impl Rng) -> Result<Self, ProposerError> {
        params.check()?;
        let mut store = Params::new();
        let encoder = PointNet2::new(&mut store, "encoder", &params.encoder, rng)?;
        let width = params.head[0];
        let feature_in = Linear::new(&mut store, "score.feature", params.encoder.feature(), width, rng)?;
        let query_in = Linear::without_bias(&mut store, "score.query", params.query_width(), width, rng)?;
        let widths: Vec<usize> = params.head.iter().copied().chain([1]).collect();
        let head = Mlp::new(&mut store, "score.head", &widths, false, rng)?;
        let grid = equivolumetric_grid(params.grid_level);
        let grid_queries = encode(&grid, params.fourier_components)?;
        Ok(Self { params, store, encoder, feature_in, query_in, head, grid, grid_queries })
    }

    /// One feature per scene cloud, `[B, feature]`.
    pub fn features(&self, clouds: &[Vec<Point3<f32>>]) -> Result<Tensor, ProposerError> {
        self.encoder.forward(clouds)
    }

    /// Scores `[B, Q]` of `queries` (encoded rotations, `[B, Q, width]`, or `[Q, width]`
    /// shared by every cloud) against `features` (`[B, feature]`).
    fn scores(&self, features: &Tensor, queries: &Tensor) -> Result<Tensor, ProposerError> {
        let batch = features.dim(0)?;
        let width = self.params.head[0];
        let f = self.feature_in.forward(features)?.reshape((batch, 1, width))?;
        let (q, rows) = match queries.rank() {
            2 => {
                let n = queries.dim(0)?;
                (self.query_in.forward(queries)?.reshape((1, n, width))?, n)
            }
            _ => {
                let (b, n, w) = queries.dims3()?;
                (self.query_in.forward(&queries.reshape((b * n, w))?)?.reshape((b, n, width))?, n)
            }
        };
        let h = f.broadcast_add(&q)?.relu()?.reshape((batch * rows, width))?;
        Ok(self.head.forward(&h)?.reshape((batch, rows))?)
    }

    /// The training loss of one batch: `truth[b]` is cloud `b`'s true rotation; each sample's
    /// softmax runs over `train_rotations − 1` uniform rotations from `rng` and the true one.
    /// Returns the mean negative log-probability (a scalar tensor to differentiate).
    pub fn softmax_loss(
        &self,
        features: &Tensor,
        truth: &[Rotation3<f32>],
        rng: &mut impl Rng,
    ) -> Result<Tensor, ProposerError> {
        let n = self.params.train_rotations;
        let rotations: Vec<Rotation3<f32>> = truth
            .iter()
            .flat_map(|t| (0..n - 1).map(|_| uniform_rotation(rng)).chain([*t]).collect::<Vec<_>>())
            .collect();
        let queries = encode(&rotations, self.params.fourier_components)?.reshape((
            truth.len(),
            n,
            self.params.query_width(),
        ))?;
        let scores = self.scores(features, &queries)?;
        let log_p = scores.narrow(1, n - 1, 1)?.squeeze(1)?.sub(&scores.log_sum_exp(1)?)?;
        Ok(log_p.mean_all()?.neg()?)
    }

    /// `ln(|grid| / π²)`: what turns a softmax over the grid into a density on SO(3).
    fn log_grid_share(&self) -> f64 {
        (self.grid.len() as f64 / SO3_VOLUME).ln()
    }

    /// `log p(R | X)` on the grid's normalisation, for one rotation per cloud: the density the
    /// reference evaluates held-out grasps by. `[B]`.
    pub fn log_density(
        &self,
        features: &Tensor,
        rotations: &[Rotation3<f32>],
    ) -> Result<Vec<f32>, ProposerError> {
        let grid = self.scores(features, &self.grid_queries)?;
        let batch = rotations.len();
        let queries = encode(rotations, self.params.fourier_components)?.reshape((
            batch,
            1,
            self.params.query_width(),
        ))?;
        let own = self.scores(features, &queries)?.squeeze(1)?;
        Ok((own.sub(&grid.log_sum_exp(1)?)? + self.log_grid_share())?.to_vec1()?)
    }

    /// `k` rotations drawn from the grid for each cloud, by the model's probabilities, each
    /// with its `log p(R | X)`: `[B][k]`.
    pub fn sample(
        &self,
        features: &Tensor,
        k: usize,
        rng: &mut impl Rng,
    ) -> Result<Vec<Vec<Draw>>, ProposerError> {
        let scores = self.scores(features, &self.grid_queries)?;
        let log_p =
            (scores.broadcast_sub(&scores.log_sum_exp(D::Minus1)?.unsqueeze(1)?)? + self.log_grid_share())?;
        let log_p: Vec<Vec<f32>> = log_p.to_vec2()?;
        log_p
            .iter()
            .map(|row| {
                let weights = WeightedIndex::new(row.iter().map(|l| f64::from(*l).exp())).map_err(|e| {
                    ProposerError::NonFiniteOutput {
                        what: "GraspIPDF's grid probabilities",
                        problem: e.to_string(),
                    }
                })?;
                Ok((0..k)
                    .map(|_| {
                        let i = weights.sample(rng);
                        Draw { rotation: self.grid[i], log_prob: row[i] }
                    })
                    .collect())
            })
            .collect()
    }
}

impl Trainable for GraspIpdf {
    const NAME: &'static str = "ipdf";
    const FORMAT: &'static str = "unidex-ipdf/1";
    type Shape = IpdfParams;

    fn build(shape: IpdfParams, rng: &mut ChaCha8Rng) -> Result<Self, ProposerError> {
        Self::new(shape, rng)
    }

    fn shape(&self) -> &IpdfParams {
        &self.params
    }

    fn points(&self) -> usize {
        self.params.encoder.points
    }

    fn store(&self) -> &Params {
        &self.store
    }

    fn store_mut(&mut self) -> &mut Params {
        &mut self.store
    }

    fn loss(&self, batch: &Batch, rng: &mut ChaCha8Rng) -> Result<Tensor, ProposerError> {
        self.softmax_loss(&self.features(&batch.clouds)?, &batch.rotations, rng)
    }

    fn log_likelihood(&self, batch: &Batch) -> Result<Vec<f32>, ProposerError> {
        self.log_density(&self.features(&batch.clouds)?, &batch.rotations)
    }
}

/// The query encoding of `rotations`, `[n, 18·fourier_components]`.
pub fn encode(rotations: &[Rotation3<f32>], fourier_components: usize) -> Result<Tensor, ProposerError> {
    let width = 18 * fourier_components;
    let mut out = Vec::with_capacity(rotations.len() * width);
    for r in rotations {
        let m = r.matrix();
        for l in 0..fourier_components {
            let f = (1u32 << l) as f32;
            for i in 0..3 {
                for j in 0..3 {
                    out.push((f * m[(i, j)]).sin());
                }
            }
            for i in 0..3 {
                for j in 0..3 {
                    out.push((f * m[(i, j)]).cos());
                }
            }
        }
    }
    Ok(Tensor::from_vec(out, (rotations.len(), width), &Device::Cpu)?)
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use unidex_common::optim::Adam;

    use super::*;
    use crate::so3::angle_between;
    use crate::training::Trainable;

    /// Two scenes, each with one true rotation: the model learns to put its density there, and
    /// its samples come from near it — the density is conditional on the cloud.
    #[test]
    fn the_density_learns_where_each_scene_is_grasped_and_samples_from_there() {
        let params = IpdfParams::smoke();
        let rng = &mut ChaCha8Rng::seed_from_u64(11);
        let mut ipdf = GraspIpdf::new(params.clone(), rng).unwrap();
        let n = params.encoder.points;
        // A tall box and a flat one, the kind of shapes that call for different hand rotations.
        let tall: Vec<Point3<f32>> = (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-0.02..0.02),
                    rng.random_range(-0.02..0.02),
                    rng.random_range(0.0..0.15),
                )
            })
            .collect();
        let flat: Vec<Point3<f32>> = (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                    rng.random_range(0.0..0.02),
                )
            })
            .collect();
        let clouds = [tall, flat];
        let truth = [
            Rotation3::from_axis_angle(&Vector3::x_axis(), 1.5),
            Rotation3::from_axis_angle(&Vector3::y_axis(), 2.5),
        ];
        let mut adam = Adam::new(ipdf.store().len(), 0.9, 0.999, 1e-8);
        let before = ipdf.log_density(&ipdf.features(&clouds).unwrap(), &truth).unwrap();
        for _ in 0..400 {
            let features = ipdf.features(&clouds).unwrap();
            let grads = ipdf.softmax_loss(&features, &truth, rng).unwrap().backward().unwrap();
            ipdf.store_mut().adam_step(&mut adam, &grads, 3e-3, 0.0).unwrap();
        }
        let features = ipdf.features(&clouds).unwrap();
        let after = ipdf.log_density(&features, &truth).unwrap();
        let uniform = -(SO3_VOLUME.ln() as f32);
        assert!(
            before.iter().all(|l| (l - uniform).abs() < 1.0),
            "an untrained model is near uniform: {before:?}"
        );
        assert!(after.iter().all(|&l| l > uniform + 2.0), "log p of the truth {after:?}, uniform {uniform}");
        // Each scene's density is its own: the other scene's rotation scores lower.
        let swapped = ipdf.log_density(&features, &[truth[1], truth[0]]).unwrap();
        assert!(swapped[0] < after[0] && swapped[1] < after[1], "{swapped:?} vs {after:?}");
        let samples = ipdf.sample(&features, 64, rng).unwrap();
        for (s, t) in samples.iter().zip(&truth) {
            let near = s.iter().filter(|d| angle_between(&d.rotation, t) < 0.6).count();
            assert!(near > 32, "{near} of 64 samples within 0.6 rad of the truth");
            assert!(s.iter().all(|d| d.log_prob.is_finite()));
        }
    }
}
