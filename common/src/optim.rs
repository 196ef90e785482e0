//! Adam over a flat parameter buffer, with moments a checkpoint can store (candle-nn's AdamW
//! keeps them private): the one optimiser the learner's PPO and the proposer's models step.

use std::collections::HashMap;

use rayon::prelude::*;

use crate::policy::PolicyError;
use crate::policy::layout::{ParamLayout, Reader, layout_blobs, serialize};

/// Elements per parallel task: big enough to amortise the split, small enough to balance.
const CHUNK: usize = 1 << 15;

/// Adam (torch's defaults and bias correction), first and second moments per parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    m: Vec<f32>,
    v: Vec<f32>,
    step: u64,
    beta1: f32,
    beta2: f32,
    eps: f32,
}

impl Adam {
    /// Zero moments for `len` parameters.
    #[must_use]
    pub fn new(len: usize, beta1: f32, beta2: f32, eps: f32) -> Self {
        Self { m: vec![0.0; len], v: vec![0.0; len], step: 0, beta1, beta2, eps }
    }

    /// Steps taken.
    #[must_use]
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// One step on `params` with `grads × grad_scale` (the clip factor, fused here to save a
    /// pass over the gradients).
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f32, grad_scale: f32) {
        assert!(params.len() == self.m.len() && grads.len() == self.m.len(), "Adam buffer lengths");
        self.step += 1;
        let t = self.step as i32;
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let step_size = lr / (1.0 - b1.powi(t));
        let inv_bc2_sqrt = 1.0 / (1.0 - b2.powi(t)).sqrt();
        params
            .par_chunks_mut(CHUNK)
            .zip(grads.par_chunks(CHUNK))
            .zip(self.m.par_chunks_mut(CHUNK))
            .zip(self.v.par_chunks_mut(CHUNK))
            .for_each(|(((p, g), m), v)| {
                for i in 0..p.len() {
                    let g = g[i] * grad_scale;
                    m[i] = b1 * m[i] + (1.0 - b1) * g;
                    v[i] = b2 * v[i] + (1.0 - b2) * g * g;
                    p[i] -= step_size * m[i] / (v[i].sqrt() * inv_bc2_sqrt + eps);
                }
            });
    }

    /// The moments (`adam.m.<name>`, `adam.v.<name>`) and the step count (metadata
    /// `adam.step`, plus `extra`) as safetensors bytes.
    pub fn to_safetensors(
        &self,
        layout: &ParamLayout,
        extra: HashMap<String, String>,
    ) -> Result<Vec<u8>, PolicyError> {
        let mut blobs = layout_blobs(layout, &self.m, "adam.m.");
        blobs.extend(layout_blobs(layout, &self.v, "adam.v."));
        let mut meta = extra;
        meta.insert("adam.step".into(), self.step.to_string());
        serialize(&blobs, meta)
    }

    /// Restores moments and step count from [`Self::to_safetensors`] bytes; returns the
    /// metadata for the caller's own counters. Nothing changes on error.
    pub fn load_safetensors(
        &mut self,
        layout: &ParamLayout,
        bytes: &[u8],
    ) -> Result<HashMap<String, String>, PolicyError> {
        let r = Reader::new(bytes)?;
        let (mut m, mut v) = (vec![0.0; layout.len()], vec![0.0; layout.len()]);
        r.layout_into(layout, &mut m, "adam.m.")?;
        r.layout_into(layout, &mut v, "adam.v.")?;
        self.step = r.meta("adam.step")?;
        (self.m, self.v) = (m, v);
        Ok(r.metadata)
    }
}

/// Global L2 norm of `grads` (f64 across chunks).
#[must_use]
pub fn grad_norm(grads: &[f32]) -> f32 {
    grads.par_chunks(CHUNK).map(|c| f64::from(c.iter().map(|g| g * g).sum::<f32>())).sum::<f64>().sqrt()
        as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_torch_adam_by_hand() {
        // torch.optim.Adam(lr=0.1) on p = 1 with grads 0.5 then −1: after step 1, p = 1 − 0.1
        // (m̂/√v̂ = 1); after step 2, m = 0.05·0.9 − 0.1 = −0.055, v = 0.00025·0.999 + 0.001.
        let mut adam = Adam::new(1, 0.9, 0.999, 1e-8);
        let mut p = [1.0f32];
        adam.step(&mut p, &[0.5], 0.1, 1.0);
        assert!((p[0] - 0.9).abs() < 1e-6);
        adam.step(&mut p, &[-2.0], 0.1, 0.5);
        let (m, v) = (-0.055f32, 0.000_249_75f32 + 0.001);
        let want = 0.9 - 0.1 * (m / 0.19) / ((v / (1.0 - 0.999f32.powi(2))).sqrt() + 1e-8);
        assert!((p[0] - want).abs() < 1e-5, "{} vs {want}", p[0]);
        assert_eq!(adam.steps(), 2);
    }

    #[test]
    fn moments_round_trip() {
        let mut layout = ParamLayout::default();
        layout.push("a".into(), vec![2, 2]);
        layout.push("b".into(), vec![3]);
        let mut adam = Adam::new(7, 0.9, 0.999, 1e-8);
        let mut p = vec![0.1; 7];
        adam.step(&mut p, &[0.3, -0.2, 1.0, 0.0, 5.0, -1.0, 0.7], 1e-3, 1.0);
        let bytes = adam.to_safetensors(&layout, HashMap::from([("lr".into(), "0.001".into())])).unwrap();
        let mut back = Adam::new(7, 0.9, 0.999, 1e-8);
        let meta = back.load_safetensors(&layout, &bytes).unwrap();
        assert_eq!(back, adam);
        assert_eq!(meta["lr"], "0.001");
    }

    #[test]
    fn norm() {
        assert!((grad_norm(&[3.0, 4.0]) - 5.0).abs() < 1e-6);
    }
}
