//! GraspGlow (UniDexGrasp §B.1; Kingma & Dhariwal 2018): a conditional normalising flow over
//! the hand root's translation and joints, in the frame the rotation canonicalises, so that
//! with GraspIPDF the likelihood of a whole grasp is exact:
//! `log p(R, t, θ | X) = log p(R | X) + log p(R⁻¹t, θ | R⁻¹X)`.
//!
//! - Input: `x = (R⁻¹t, θ)`, 3 + J numbers; condition: a PointNet feature of the scene cloud
//!   turned by `R⁻¹`.
//! - `steps` × (ActNorm, initialised from the first batch; an LU-parametrised invertible
//!   linear map `W = P·L·(U + diag(eˢ))`, log-det `Σ s`; an affine coupling of one half given
//!   the other half and the condition, alternating halves, its conditioner a residual MLP).
//! - Base: a standard normal. Sampling runs the flow backwards from `candidates` normal draws
//!   per rotation and keeps the most probable.
//!
//! The reference's conditioner has batch norm and dropout 0.5; this one has the dropout (while
//! training only) and no batch norm.

use candle_core::{DType, Device, Tensor, Var};
use nalgebra::{DMatrix, Point3, Rotation3, Vector3};
use rand::Rng;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use unidex_common::policy::layout::normal;

use crate::ProposerError;
use crate::net::{Linear, Params, PointNet};
use crate::preset::Preset;
use crate::training::{Batch, SceneParams, Trainable};

/// Scene clouds turned and encoded at once when sampling: bounds a query's memory.
const CONTEXT_CHUNK: usize = 8;

/// The smallest spread ActNorm's start divides by (m or rad).
const ACTNORM_MIN_STD: f32 = 1e-3;

/// GraspGlow's shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GlowParams {
    /// The context PointNet's widths; the last is the feature size (reference: 1024).
    pub context: Vec<usize>,
    /// Points of the scene cloud (reference: 3000).
    pub points: usize,
    /// Flow steps (reference: 21).
    pub steps: usize,
    /// The conditioner's hidden width (reference: 64).
    pub hidden: usize,
    /// The conditioner's residual blocks (reference: 2).
    pub blocks: usize,
    /// Dropout inside each residual block while training (reference: 0.5).
    pub dropout: f32,
    /// Samples drawn per rotation, the most probable kept (reference: 8).
    pub candidates: usize,
    /// The hand's joints (22 for the ShadowHand).
    pub joints: usize,
    /// How the scene cloud is made from the object and the table.
    pub scene: SceneParams,
}

impl GlowParams {
    /// The reference's sizes (`../shared/SPEC.md`, "Reference settings").
    #[must_use]
    pub fn paper() -> Self {
        Self {
            context: vec![64, 128, 1024],
            points: 3000,
            steps: 21,
            hidden: 64,
            blocks: 2,
            dropout: 0.5,
            candidates: 8,
            joints: 22,
            scene: SceneParams::default(),
        }
    }

    /// The reference's flow with a sixth of its points and a quarter of its context width,
    /// for a CPU.
    #[must_use]
    pub fn cpu() -> Self {
        Self { context: vec![64, 128, 256], points: 512, ..Self::paper() }
    }

    /// A small model for tests.
    #[must_use]
    pub fn smoke() -> Self {
        Self {
            context: vec![32, 64],
            points: 128,
            steps: 4,
            hidden: 32,
            blocks: 1,
            dropout: 0.0,
            ..Self::paper()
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

    /// Numbers the flow models: the translation and the joints.
    #[must_use]
    pub fn dims(&self) -> usize {
        3 + self.joints
    }

    fn check(&self) -> Result<(), ProposerError> {
        let bad = |what: &'static str, problem: &str| {
            Err(ProposerError::InvalidParams { what, problem: problem.into() })
        };
        if self.context.is_empty() || self.context.contains(&0) || self.points == 0 {
            return bad("glow.context", "needs points and at least one width, none 0");
        }
        if self.steps == 0 || self.hidden == 0 || self.candidates == 0 {
            return bad("glow.steps", "steps, hidden and candidates must be at least 1");
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad("glow.dropout", "must be in [0, 1)");
        }
        Ok(())
    }
}

/// One flow step: ActNorm, the invertible linear map, the coupling.
#[derive(Debug)]
struct FlowStep {
    prefix: String,
    bias: Var,
    log_scale: Var,
    /// `P` as a matrix (fixed, drawn from the step's index).
    permutation: Tensor,
    lower: Var,
    upper: Var,
    log_diag: Var,
    /// Whether the coupling keeps the first half (else the second).
    keeps_first: bool,
    conditioner: Conditioner,
}

/// The coupling's network: `[kept half, condition] → hidden → residual blocks → (scale, shift)`.
#[derive(Debug)]
struct Conditioner {
    input: Linear,
    blocks: Vec<(Linear, Linear)>,
    output: Linear,
}

impl Conditioner {
    /// Each block is `h + B(dropout(relu(A(relu(h)))))`, dropout only while training.
    fn forward(&self, x: &Tensor, dropout: &mut Option<Dropout<'_>>) -> Result<Tensor, ProposerError> {
        let mut h = self.input.forward(x)?;
        for (a, b) in &self.blocks {
            let mut inner = a.forward(&h.relu()?)?.relu()?;
            if let Some(d) = dropout.as_mut() {
                inner = d.apply(&inner)?;
            }
            h = (&h + b.forward(&inner)?)?;
        }
        self.output.forward(&h.relu()?)
    }
}

/// Dropout while training: each unit zeroed with probability `rate`, the rest scaled by
/// `1 / (1 − rate)`; the masks come from the step's generator, so a run is reproducible.
struct Dropout<'r> {
    rate: f32,
    rng: &'r mut ChaCha8Rng,
}

impl Dropout<'_> {
    fn apply(&mut self, x: &Tensor) -> Result<Tensor, ProposerError> {
        let keep = 1.0 - self.rate;
        let mask: Vec<f32> = (0..x.elem_count())
            .map(|_| if self.rng.random::<f32>() < keep { 1.0 / keep } else { 0.0 })
            .collect();
        Ok(x.mul(&Tensor::from_vec(mask, x.shape(), &Device::Cpu)?)?)
    }
}

/// The model.
#[derive(Debug)]
pub struct GraspGlow {
    params: GlowParams,
    store: Params,
    context: PointNet,
    steps: Vec<FlowStep>,
    /// The strict lower and upper triangles' masks, `[D, D]`.
    masks: (Tensor, Tensor),
}

/// One grasp drawn for a rotation: the hand root's translation (scene frame) and joints.
#[derive(Clone, Debug, PartialEq)]
pub struct GlowDraw {
    /// The hand root's position.
    pub translation: Vector3<f32>,
    /// The joints (rad).
    pub joints: Vec<f32>,
    /// `log p(R⁻¹t, θ | R⁻¹X)`.
    pub log_prob: f32,
}

impl GraspGlow {
    /// A freshly initialised model: each coupling starts as a fixed scale and no shift (its
    /// output layer zero), each linear map as its permutation.
    pub fn new(params: GlowParams, rng: &mut impl Rng) -> Result<Self, ProposerError> {
        params.check()?;
        let d = params.dims();
        let half = d / 2;
        let mut store = Params::new();
        let context = PointNet::new(&mut store, "context", &params.context, rng)?;
        let feature = *params.context.last().expect("checked");
        let mut steps = Vec::with_capacity(params.steps);
        for k in 0..params.steps {
            let prefix = format!("flow.{k}");
            let keeps_first = k % 2 == 0;
            let (kept, changed) = if keeps_first { (half, d - half) } else { (d - half, half) };
            let zeros = |n: usize| vec![0.0f32; n];
            let bias = store.register(format!("{prefix}.actnorm.bias"), vec![d], zeros(d))?;
            let log_scale = store.register(format!("{prefix}.actnorm.log_scale"), vec![d], zeros(d))?;
            let lower = store.register(format!("{prefix}.linear.lower"), vec![d, d], zeros(d * d))?;
            let upper = store.register(format!("{prefix}.linear.upper"), vec![d, d], zeros(d * d))?;
            let log_diag = store.register(format!("{prefix}.linear.log_diag"), vec![d], zeros(d))?;
            let c = format!("{prefix}.coupling");
            let input = Linear::new(&mut store, &format!("{c}.input"), kept + feature, params.hidden, rng)?;
            let blocks = (0..params.blocks)
                .map(|b| {
                    Ok((
                        Linear::new(
                            &mut store,
                            &format!("{c}.block{b}.0"),
                            params.hidden,
                            params.hidden,
                            rng,
                        )?,
                        Linear::new(
                            &mut store,
                            &format!("{c}.block{b}.1"),
                            params.hidden,
                            params.hidden,
                            rng,
                        )?,
                    ))
                })
                .collect::<Result<_, ProposerError>>()?;
            let output = Linear::new(&mut store, &format!("{c}.output"), params.hidden, 2 * changed, rng)?;
            store.set(&format!("{c}.output.weight"), &zeros(2 * changed * params.hidden))?;
            store.set(&format!("{c}.output.bias"), &zeros(2 * changed))?;
            steps.push(FlowStep {
                prefix,
                bias,
                log_scale,
                permutation: permutation(d, k)?,
                lower,
                upper,
                log_diag,
                keeps_first,
                conditioner: Conditioner { input, blocks, output },
            });
        }
        let lower_mask: Vec<f32> = (0..d * d).map(|i| f32::from(u8::from(i / d > i % d))).collect();
        let upper_mask: Vec<f32> = (0..d * d).map(|i| f32::from(u8::from(i / d < i % d))).collect();
        let masks = (
            Tensor::from_vec(lower_mask, (d, d), &Device::Cpu)?,
            Tensor::from_vec(upper_mask, (d, d), &Device::Cpu)?,
        );
        Ok(Self { params, store, context, steps, masks })
    }

    /// The condition of each example: the PointNet feature of its scene turned by `R⁻¹`.
    fn condition(
        &self,
        clouds: &[Vec<Point3<f32>>],
        rotations: &[Rotation3<f32>],
    ) -> Result<Tensor, ProposerError> {
        let turned: Vec<Vec<Point3<f32>>> = clouds
            .iter()
            .zip(rotations)
            .map(|(c, r)| c.iter().map(|p| r.inverse_transform_point(p)).collect())
            .collect();
        self.context.forward(&turned)
    }

    /// `x = (R⁻¹t, θ)` of each example, `[B, D]`.
    fn inputs(&self, batch: &Batch) -> Result<Tensor, ProposerError> {
        let mut x: Vec<f32> = Vec::with_capacity(batch.rotations.len() * self.params.dims());
        for ((r, t), joints) in batch.rotations.iter().zip(&batch.translations).zip(&batch.joints) {
            if joints.len() != self.params.joints {
                return Err(ProposerError::InvalidParams {
                    what: "glow.joints",
                    problem: format!(
                        "the model has {} joints, the grasp {}",
                        self.params.joints,
                        joints.len()
                    ),
                });
            }
            x.extend(r.inverse_transform_vector(t).iter());
            x.extend(joints);
        }
        let rows = batch.rotations.len();
        Ok(Tensor::from_vec(x, (rows, self.params.dims()), &Device::Cpu)?)
    }

    /// `W = P·L·(U + diag(eˢ))` of a step.
    fn weight(&self, step: &FlowStep) -> Result<Tensor, ProposerError> {
        let d = self.params.dims();
        let eye = Tensor::eye(d, DType::F32, &Device::Cpu)?;
        let l = (step.lower.as_tensor() * &self.masks.0)?.add(&eye)?;
        let diag = eye.broadcast_mul(&step.log_diag.exp()?.unsqueeze(0)?)?;
        let u = (step.upper.as_tensor() * &self.masks.1)?.add(&diag)?;
        Ok(step.permutation.matmul(&l)?.matmul(&u)?)
    }

    /// Halves of `x` (kept, changed) as step `step` splits them.
    fn split(&self, step: &FlowStep, x: &Tensor) -> Result<(Tensor, Tensor), ProposerError> {
        let d = self.params.dims();
        let half = d / 2;
        Ok(if step.keeps_first {
            (x.narrow(1, 0, half)?, x.narrow(1, half, d - half)?)
        } else {
            (x.narrow(1, half, d - half)?, x.narrow(1, 0, half)?)
        })
    }

    fn join(step: &FlowStep, kept: &Tensor, changed: &Tensor) -> Result<Tensor, ProposerError> {
        Ok(if step.keeps_first {
            Tensor::cat(&[kept, changed], 1)?
        } else {
            Tensor::cat(&[changed, kept], 1)?
        })
    }

    /// The coupling's log-scale and shift for the kept half, `[B, changed]` each.
    fn coupling(
        &self,
        step: &FlowStep,
        kept: &Tensor,
        condition: &Tensor,
        dropout: &mut Option<Dropout<'_>>,
    ) -> Result<(Tensor, Tensor), ProposerError> {
        let h = step.conditioner.forward(&Tensor::cat(&[kept, condition], 1)?, dropout)?;
        let changed = h.dim(1)? / 2;
        // log σ(raw + 2) = −softplus(−raw − 2), computed without overflow: the scale starts
        // near 0.88 and stays in (0, 1), as in Glow.
        let v = (h.narrow(1, 0, changed)? + 2.0)?.neg()?;
        let softplus = (v.relu()? + v.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?)?;
        let log_scale = softplus.neg()?;
        Ok((log_scale, h.narrow(1, changed, changed)?))
    }

    /// Data to the base: `z` and `log|det ∂z/∂x|` per example.
    fn forward(
        &self,
        x: &Tensor,
        condition: &Tensor,
        dropout: &mut Option<Dropout<'_>>,
    ) -> Result<(Tensor, Tensor), ProposerError> {
        let rows = x.dim(0)?;
        let mut h = x.clone();
        let mut log_det = Tensor::zeros(rows, DType::F32, &Device::Cpu)?;
        for step in &self.steps {
            let (out, coupling_log_det) = self.step_forward(step, &h, condition, dropout)?;
            let per_step = (step.log_scale.sum_all()? + step.log_diag.sum_all()?)?;
            log_det = log_det.broadcast_add(&per_step)?.add(&coupling_log_det)?;
            h = out;
        }
        Ok((h, log_det))
    }

    /// One step on `h`: ActNorm, the linear map, the coupling. Returns the output and the
    /// coupling's log-det per example (ActNorm's and the map's are the same for every one).
    fn step_forward(
        &self,
        step: &FlowStep,
        h: &Tensor,
        condition: &Tensor,
        dropout: &mut Option<Dropout<'_>>,
    ) -> Result<(Tensor, Tensor), ProposerError> {
        let h = h.broadcast_add(&step.bias)?.broadcast_mul(&step.log_scale.exp()?)?;
        let h = h.matmul(&self.weight(step)?.t()?)?;
        let (kept, changed) = self.split(step, &h)?;
        let (log_scale, shift) = self.coupling(step, &kept, condition, dropout)?;
        let changed = (changed + shift)?.mul(&log_scale.exp()?)?;
        Ok((Self::join(step, &kept, &changed)?, log_scale.sum(1)?))
    }

    /// Base to data: `x` for each `z` (no gradient).
    fn inverse(&self, z: &Tensor, condition: &Tensor) -> Result<Tensor, ProposerError> {
        let mut h = z.clone();
        for step in self.steps.iter().rev() {
            let (kept, changed) = self.split(step, &h)?;
            let (log_scale, shift) = self.coupling(step, &kept, condition, &mut None)?;
            let changed = changed.mul(&log_scale.neg()?.exp()?)?.sub(&shift)?;
            h = Self::join(step, &kept, &changed)?;
            h = h.matmul(&inverse(&self.weight(step)?)?.t()?)?;
            h = h.broadcast_mul(&step.log_scale.neg()?.exp()?)?.broadcast_sub(&step.bias)?;
        }
        Ok(h)
    }

    /// `log p(x | condition)` per example: the base's density of `z` plus the log-det.
    fn log_prob(
        &self,
        x: &Tensor,
        condition: &Tensor,
        dropout: &mut Option<Dropout<'_>>,
    ) -> Result<Tensor, ProposerError> {
        let (z, log_det) = self.forward(x, condition, dropout)?;
        let d = self.params.dims() as f64;
        let base = (z.sqr()?.sum(1)? * -0.5)?.affine(1.0, -0.5 * d * std::f64::consts::TAU.ln())?;
        Ok((base + log_det)?)
    }

    /// For each rotation of the scene `cloud`, `candidates` draws from the flow, the most
    /// probable kept: the translation (turned back by `R`) and joints.
    pub fn sample(
        &self,
        cloud: &[Point3<f32>],
        rotations: &[Rotation3<f32>],
        rng: &mut impl Rng,
    ) -> Result<Vec<GlowDraw>, ProposerError> {
        let c = self.params.candidates;
        let d = self.params.dims();
        if rotations.is_empty() {
            return Ok(Vec::new());
        }
        // One context per distinct rotation (GraspIPDF draws grid cells with replacement),
        // CONTEXT_CHUNK clouds at a time, so a query's memory stays bounded whatever its K.
        let mut distinct: Vec<Rotation3<f32>> = Vec::new();
        let index: Vec<u32> = rotations
            .iter()
            .map(|r| {
                let i = distinct.iter().position(|d| d == r).unwrap_or_else(|| {
                    distinct.push(*r);
                    distinct.len() - 1
                });
                i as u32
            })
            .collect();
        let contexts = distinct
            .chunks(CONTEXT_CHUNK)
            .map(|chunk| self.condition(&vec![cloud.to_vec(); chunk.len()], chunk))
            .collect::<Result<Vec<_>, _>>()?;
        let rows: Vec<u32> = index.iter().flat_map(|&i| std::iter::repeat_n(i, c)).collect();
        let condition = Tensor::cat(&contexts, 0)?
            .index_select(&Tensor::from_vec(rows, rotations.len() * c, &Device::Cpu)?, 0)?;
        let z: Vec<f32> = (0..rotations.len() * c * d).map(|_| normal(rng) as f32).collect();
        let z = Tensor::from_vec(z, (rotations.len() * c, d), &Device::Cpu)?;
        let x = self.inverse(&z, &condition)?;
        let log_p: Vec<f32> = self.log_prob(&x, &condition, &mut None)?.to_vec1()?;
        let x: Vec<Vec<f32>> = x.to_vec2()?;
        rotations
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let best = (i * c..(i + 1) * c)
                    .filter(|&j| log_p[j].is_finite())
                    .max_by(|&a, &b| log_p[a].total_cmp(&log_p[b]))
                    .ok_or(ProposerError::NonFiniteOutput {
                        what: "GraspGlow's samples' log-probabilities",
                        problem: format!("none of {c} is finite"),
                    })?;
                let row = &x[best];
                Ok(GlowDraw {
                    translation: r * Vector3::new(row[0], row[1], row[2]),
                    joints: row[3..].to_vec(),
                    log_prob: log_p[best],
                })
            })
            .collect()
    }
}

impl Trainable for GraspGlow {
    const NAME: &'static str = "glow";
    const FORMAT: &'static str = "unidex-glow/1";
    type Shape = GlowParams;

    fn build(shape: GlowParams, rng: &mut ChaCha8Rng) -> Result<Self, ProposerError> {
        Self::new(shape, rng)
    }

    fn shape(&self) -> &GlowParams {
        &self.params
    }

    fn points(&self) -> usize {
        self.params.points
    }

    fn store(&self) -> &Params {
        &self.store
    }

    fn store_mut(&mut self) -> &mut Params {
        &mut self.store
    }

    /// ActNorm's data-dependent start: each step's input made zero-mean and unit-variance
    /// over the first batch.
    fn initialise(&mut self, batch: &Batch) -> Result<(), ProposerError> {
        let condition = self.condition(&batch.clouds, &batch.rotations)?;
        let mut h = self.inputs(batch)?;
        for k in 0..self.steps.len() {
            let mean = h.mean(0)?;
            let std = h.broadcast_sub(&mean)?.sqr()?.mean(0)?.sqrt()?;
            let bias: Vec<f32> = mean.neg()?.to_vec1()?;
            // A number the data hold (nearly) constant is scaled as if it varied by
            // ACTNORM_MIN_STD, not blown up.
            let log_scale: Vec<f32> =
                std.to_vec1::<f32>()?.iter().map(|s| -s.max(ACTNORM_MIN_STD).ln()).collect();
            let prefix = self.steps[k].prefix.clone();
            self.store.set(&format!("{prefix}.actnorm.bias"), &bias)?;
            self.store.set(&format!("{prefix}.actnorm.log_scale"), &log_scale)?;
            h = self.step_forward(&self.steps[k], &h, &condition, &mut None)?.0;
        }
        Ok(())
    }

    fn loss(&self, batch: &Batch, rng: &mut ChaCha8Rng) -> Result<Tensor, ProposerError> {
        let condition = self.condition(&batch.clouds, &batch.rotations)?;
        let mut dropout = (self.params.dropout > 0.0).then_some(Dropout { rate: self.params.dropout, rng });
        Ok(self.log_prob(&self.inputs(batch)?, &condition, &mut dropout)?.mean_all()?.neg()?)
    }

    fn log_likelihood(&self, batch: &Batch) -> Result<Vec<f32>, ProposerError> {
        let condition = self.condition(&batch.clouds, &batch.rotations)?;
        Ok(self.log_prob(&self.inputs(batch)?, &condition, &mut None)?.to_vec1()?)
    }
}

/// Step `k`'s permutation matrix, drawn from `k` alone so a loaded model has its own.
fn permutation(d: usize, k: usize) -> Result<Tensor, ProposerError> {
    let mut order: Vec<usize> = (0..d).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(k as u64));
    let mut p = vec![0.0f32; d * d];
    for (row, &col) in order.iter().enumerate() {
        p[row * d + col] = 1.0;
    }
    Ok(Tensor::from_vec(p, (d, d), &Device::Cpu)?)
}

/// The inverse of a square matrix tensor, in f64.
fn inverse(w: &Tensor) -> Result<Tensor, ProposerError> {
    let d = w.dim(0)?;
    let values: Vec<f32> = w.flatten_all()?.to_vec1()?;
    let m = DMatrix::from_row_iterator(d, d, values.iter().map(|&v| f64::from(v)));
    let inv = m.try_inverse().ok_or(ProposerError::NonFiniteOutput {
        what: "GraspGlow's linear map",
        problem: "it is singular".into(),
    })?;
    let rows: Vec<f32> =
        (0..d).flat_map(|i| (0..d).map(move |j| (i, j))).map(|(i, j)| inv[(i, j)] as f32).collect();
    Ok(Tensor::from_vec(rows, (d, d), &Device::Cpu)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use unidex_common::optim::Adam;

    fn batch(n: usize, rng: &mut ChaCha8Rng, points: usize) -> Batch {
        let cloud: Vec<Point3<f32>> = (0..points)
            .map(|_| {
                Point3::new(
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.05..0.05),
                    rng.random_range(0.0..0.1),
                )
            })
            .collect();
        let mut b = Batch::default();
        for _ in 0..n {
            let r = crate::so3::uniform_rotation(rng);
            // Grasps whose canonical translation and joints follow one rule with some noise.
            let t_local =
                Vector3::new(0.0, -0.08, 0.02) + Vector3::from_fn(|_, _| 0.005 * normal(rng) as f32);
            let joints: Vec<f32> = (0..22).map(|j| 0.05 * j as f32 + 0.05 * normal(rng) as f32).collect();
            b.clouds.push(cloud.clone());
            b.rotations.push(r);
            b.translations.push(r * t_local);
            b.joints.push(joints);
        }
        b
    }

    /// The flow runs backwards to where it came from, and its log-det is the Jacobian's.
    #[test]
    fn the_flow_inverts_and_its_density_integrates_the_change_of_variables() {
        let rng = &mut ChaCha8Rng::seed_from_u64(1);
        let params = GlowParams::smoke();
        let mut glow = GraspGlow::new(params.clone(), rng).unwrap();
        let b = batch(32, rng, params.points);
        glow.initialise(&b).unwrap();
        // Leave the identity start: a few steps of training move every part.
        let mut adam = Adam::new(glow.store.len(), 0.9, 0.999, 1e-8);
        for _ in 0..5 {
            let grads = glow.loss(&b, rng).unwrap().backward().unwrap();
            glow.store.adam_step(&mut adam, &grads, 1e-2, 0.0).unwrap();
        }
        let condition = glow.condition(&b.clouds, &b.rotations).unwrap();
        let x = glow.inputs(&b).unwrap();
        let (z, log_det) = glow.forward(&x, &condition, &mut None).unwrap();
        let back = glow.inverse(&z, &condition).unwrap();
        let err = (back - &x)
            .unwrap()
            .abs()
            .unwrap()
            .max_keepdim(0)
            .unwrap()
            .max(1)
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()[0];
        assert!(err < 1e-3, "round trip off by {err}");
        // The log-det against a finite-difference Jacobian of one example, in f64.
        let row = x.narrow(0, 0, 1).unwrap();
        let cond = condition.narrow(0, 0, 1).unwrap();
        let d = params.dims();
        let eps = 1e-3;
        let mut jac = DMatrix::<f64>::zeros(d, d);
        for j in 0..d {
            let mut bump = vec![0.0f32; d];
            bump[j] = eps;
            let bump = Tensor::from_vec(bump, (1, d), &Device::Cpu).unwrap();
            let plus: Vec<f32> = glow
                .forward(&(&row + &bump).unwrap(), &cond, &mut None)
                .unwrap()
                .0
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap();
            let minus: Vec<f32> = glow
                .forward(&(&row - &bump).unwrap(), &cond, &mut None)
                .unwrap()
                .0
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap();
            for i in 0..d {
                jac[(i, j)] = f64::from(plus[i] - minus[i]) / (2.0 * f64::from(eps));
            }
        }
        let want = jac.determinant().abs().ln();
        let got = f64::from(log_det.to_vec1::<f32>().unwrap()[0]);
        assert!((want - got).abs() < 0.05 * want.abs().max(1.0), "log-det {got}, finite differences {want}");
    }

    /// Dropout is drawn from the step's generator while training and absent when evaluating.
    #[test]
    fn dropout_acts_in_training_only_and_is_reproducible() {
        let rng = &mut ChaCha8Rng::seed_from_u64(3);
        let params = GlowParams { dropout: 0.5, ..GlowParams::smoke() };
        let mut glow = GraspGlow::new(params.clone(), rng).unwrap();
        let b = batch(16, rng, params.points);
        glow.initialise(&b).unwrap();
        // Move the couplings off their zero start so the conditioner matters.
        let mut adam = Adam::new(glow.store.len(), 0.9, 0.999, 1e-8);
        for _ in 0..3 {
            let grads = glow.loss(&b, rng).unwrap().backward().unwrap();
            glow.store.adam_step(&mut adam, &grads, 1e-2, 0.0).unwrap();
        }
        let loss = |seed: u64| {
            glow.loss(&b, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap().to_scalar::<f32>().unwrap()
        };
        assert_eq!(loss(1), loss(1));
        assert_ne!(loss(1), loss(2));
        let a = glow.log_likelihood(&b).unwrap();
        assert_eq!(a, glow.log_likelihood(&b).unwrap());
        let mean = -a.iter().sum::<f32>() / a.len() as f32;
        assert!((loss(1) - mean).abs() > 1e-4, "training sees dropout, evaluation does not");
    }

    /// Trained on grasps that follow one rule in the rotation's frame, the flow's samples
    /// follow it for rotations it never saw, and its likelihood of such grasps rises.
    #[test]
    fn the_flow_learns_the_canonical_grasp_and_samples_it_for_a_new_rotation() {
        let rng = &mut ChaCha8Rng::seed_from_u64(2);
        let params = GlowParams::smoke();
        let mut glow = GraspGlow::new(params.clone(), rng).unwrap();
        let b = batch(64, rng, params.points);
        glow.initialise(&b).unwrap();
        let before = glow.log_likelihood(&b).unwrap().iter().sum::<f32>() / 64.0;
        let mut adam = Adam::new(glow.store.len(), 0.9, 0.999, 1e-8);
        for _ in 0..200 {
            let grads = glow.loss(&b, rng).unwrap().backward().unwrap();
            glow.store.adam_step(&mut adam, &grads, 3e-3, 0.0).unwrap();
        }
        let after = glow.log_likelihood(&b).unwrap().iter().sum::<f32>() / 64.0;
        assert!(after > before + 20.0, "log-likelihood {before} → {after}");
        let r = crate::so3::uniform_rotation(rng);
        let draws = glow.sample(&b.clouds[0], &[r], rng).unwrap();
        let local = r.inverse_transform_vector(&draws[0].translation);
        assert!((local - Vector3::new(0.0, -0.08, 0.02)).norm() < 0.03, "canonical translation {local:?}");
        let joint_err = draws[0]
            .joints
            .iter()
            .enumerate()
            .map(|(j, v)| (v - 0.05 * j as f32).abs())
            .fold(0.0f32, f32::max);
        assert!(joint_err < 0.3, "joints off by up to {joint_err}");
        assert!(draws[0].log_prob.is_finite());
    }
}
