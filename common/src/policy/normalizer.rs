//! Running observation statistics: normalise by the mean and variance of everything seen so far,
//! then clip (Table 3: ±5).

use serde::{Deserialize, Serialize};

use super::PolicyError;

/// Per-feature running mean and variance, merged batch by batch (Chan et al.'s parallel form of
/// Welford's update) in f64 so millions of samples do not lose precision.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    mean: Vec<f64>,
    var: Vec<f64>,
    count: f64,
    clip: f32,
}

/// Added to the variance so a constant feature maps to 0 rather than NaN.
const VAR_EPS: f64 = 1e-8;

impl Normalizer {
    /// Statistics for `dim` features, starting at mean 0 and variance 1, clipping at `±clip`.
    #[must_use]
    pub fn new(dim: usize, clip: f32) -> Self {
        Self { mean: vec![0.0; dim], var: vec![1.0; dim], count: 0.0, clip }
    }

    /// Features per row.
    #[must_use]
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Rows merged so far.
    #[must_use]
    pub fn count(&self) -> f64 {
        self.count
    }

    /// The clip bound of normalised values.
    #[must_use]
    pub fn clip(&self) -> f32 {
        self.clip
    }

    /// The running mean and (population) variance.
    #[must_use]
    pub fn stats(&self) -> (&[f64], &[f64]) {
        (&self.mean, &self.var)
    }

    /// Rebuilds statistics from stored parts (a checkpoint).
    pub fn from_parts(mean: Vec<f64>, var: Vec<f64>, count: f64, clip: f32) -> Result<Self, PolicyError> {
        if mean.len() != var.len() {
            return Err(PolicyError::shape("normalizer variance", mean.len(), var.len()));
        }
        Ok(Self { mean, var, count, clip })
    }

    /// Merges the rows of `batch` (`[rows, dim]`, row-major) into the statistics.
    pub fn update(&mut self, batch: &[f32]) -> Result<(), PolicyError> {
        let dim = self.dim();
        if dim == 0 || !batch.len().is_multiple_of(dim) {
            return Err(PolicyError::shape("normalizer batch", format!("a multiple of {dim}"), batch.len()));
        }
        let rows = (batch.len() / dim) as f64;
        if rows == 0.0 {
            return Ok(());
        }
        let mut bmean = vec![0.0f64; dim];
        for row in batch.chunks_exact(dim) {
            for (m, &x) in bmean.iter_mut().zip(row) {
                *m += f64::from(x);
            }
        }
        bmean.iter_mut().for_each(|m| *m /= rows);
        let mut bvar = vec![0.0f64; dim];
        for row in batch.chunks_exact(dim) {
            for ((v, &m), &x) in bvar.iter_mut().zip(&bmean).zip(row) {
                *v += (f64::from(x) - m).powi(2);
            }
        }
        bvar.iter_mut().for_each(|v| *v /= rows);
        let total = self.count + rows;
        for i in 0..dim {
            let delta = bmean[i] - self.mean[i];
            let m2 = self.var[i] * self.count + bvar[i] * rows + delta * delta * self.count * rows / total;
            self.mean[i] += delta * rows / total;
            self.var[i] = m2 / total;
        }
        self.count = total;
        Ok(())
    }

    /// Writes `clip((raw - mean) / sqrt(var + ε))` for each row of `raw` into `out`.
    pub fn normalize_into(&self, raw: &[f32], out: &mut [f32]) {
        let dim = self.dim();
        assert_eq!(raw.len(), out.len(), "normalize_into lengths");
        let scale: Vec<f32> = self.var.iter().map(|v| (1.0 / (v + VAR_EPS).sqrt()) as f32).collect();
        let mean: Vec<f32> = self.mean.iter().map(|&m| m as f32).collect();
        for (o, r) in out.chunks_exact_mut(dim).zip(raw.chunks_exact(dim)) {
            for i in 0..dim {
                o[i] = ((r[i] - mean[i]) * scale[i]).clamp(-self.clip, self.clip);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merged_batches_equal_one_pass() {
        let data: Vec<f32> = (0..60).map(|i| ((i * 37) % 17) as f32 * 0.3 - 2.0).collect();
        let mut whole = Normalizer::new(3, 5.0);
        whole.update(&data).unwrap();
        let mut parts = Normalizer::new(3, 5.0);
        for chunk in data.chunks(9) {
            parts.update(chunk).unwrap();
        }
        assert_eq!(whole.count(), 20.0);
        for c in 0..3 {
            let col: Vec<f64> = data.iter().skip(c).step_by(3).map(|&x| f64::from(x)).collect();
            let mean = col.iter().sum::<f64>() / 20.0;
            let var = col.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 20.0;
            assert!((whole.stats().0[c] - mean).abs() < 1e-12 && (whole.stats().1[c] - var).abs() < 1e-12);
            assert!((parts.stats().0[c] - mean).abs() < 1e-12 && (parts.stats().1[c] - var).abs() < 1e-12);
        }
    }

    #[test]
    fn normalises_and_clips() {
        let mut n = Normalizer::new(1, 5.0);
        n.update(&[1.0, 3.0]).unwrap(); // mean 2, var 1
        let mut out = [0.0; 3];
        n.normalize_into(&[2.0, 3.0, 100.0], &mut out);
        assert!((out[0]).abs() < 1e-6 && (out[1] - 1.0).abs() < 1e-6);
        assert_eq!(out[2], 5.0);
        assert!(n.update(&[1.0, 2.0]).is_ok());
        assert!(Normalizer::new(3, 5.0).update(&[1.0, 2.0]).is_err());
    }
}
