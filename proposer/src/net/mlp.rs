//! Linear layers and shared MLPs over [`Params`], initialised as torch's `nn.Linear` is
//! (weight and bias uniform in ±1/√fan_in), named as torch names them (`{prefix}.weight`).

use candle_core::{Tensor, Var};
use rand::Rng;

use super::Params;
use crate::ProposerError;

/// `y = x Wᵀ + b` over the last axis of a 2-D input.
#[derive(Clone, Debug)]
pub struct Linear {
    weight: Var,
    bias: Option<Var>,
}

impl Linear {
    /// Registers `{prefix}.weight` (`[fan_out, fan_in]`) and `{prefix}.bias` in `params`.
    pub fn new(
        params: &mut Params,
        prefix: &str,
        fan_in: usize,
        fan_out: usize,
        rng: &mut impl Rng,
    ) -> Result<Self, ProposerError> {
        let mut layer = Self::without_bias(params, prefix, fan_in, fan_out, rng)?;
        layer.bias =
            Some(params.register(format!("{prefix}.bias"), vec![fan_out], uniform(fan_in, fan_out, rng))?);
        Ok(layer)
    }

    /// Like [`Self::new`] with no bias: `y = x Wᵀ` (one half of a layer whose input is the
    /// sum of two projections, the other half carrying the bias).
    pub fn without_bias(
        params: &mut Params,
        prefix: &str,
        fan_in: usize,
        fan_out: usize,
        rng: &mut impl Rng,
    ) -> Result<Self, ProposerError> {
        let values = uniform(fan_in, fan_out * fan_in, rng);
        let weight = params.register(format!("{prefix}.weight"), vec![fan_out, fan_in], values)?;
        Ok(Self { weight, bias: None })
    }

    /// `x` is `[rows, fan_in]`; the result `[rows, fan_out]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor, ProposerError> {
        let y = x.matmul(&self.weight.t()?)?;
        Ok(match &self.bias {
            Some(b) => y.broadcast_add(b)?,
            None => y,
        })
    }
}

/// `n` values uniform in ±1/√fan_in, torch's `nn.Linear` initialisation.
fn uniform(fan_in: usize, n: usize, rng: &mut impl Rng) -> Vec<f32> {
    let bound = 1.0 / (fan_in as f32).sqrt();
    (0..n).map(|_| rng.random_range(-bound..bound)).collect()
}

/// Linear layers with ReLU after each (after the last too when `relu_last`), on 2-D inputs.
#[derive(Clone, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
    relu_last: bool,
}

impl Mlp {
    /// Layers `widths[0] → widths[1] → …`, named `{prefix}.{l}`.
    pub fn new(
        params: &mut Params,
        prefix: &str,
        widths: &[usize],
        relu_last: bool,
        rng: &mut impl Rng,
    ) -> Result<Self, ProposerError> {
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(l, w)| Linear::new(params, &format!("{prefix}.{l}"), w[0], w[1], rng))
            .collect::<Result<_, _>>()?;
        Ok(Self { layers, relu_last })
    }

    /// `x` is `[rows, widths[0]]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor, ProposerError> {
        let mut h = x.clone();
        for (l, layer) in self.layers.iter().enumerate() {
            h = layer.forward(&h)?;
            if self.relu_last || l + 1 < self.layers.len() {
                h = h.relu()?;
            }
        }
        Ok(h)
    }
}
