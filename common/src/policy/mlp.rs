//! A multi-layer perceptron (Linear, ELU, …, Linear) over a contiguous block of the flat
//! parameter buffer, with its backward written out: three matrix products per layer and a fused
//! ELU, into buffers that are kept between calls.

use gemm::Parallelism;

use super::kernels::{
    col_sums, elu_backward, elu_forward, fill_rows, grad_input, grad_weight, linear_forward,
};
use super::layout::ParamLayout;

/// Layer `l`'s place in the block: weight `[out, in]` at `w`, bias `[out]` at `b`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Layer {
    fan_in: usize,
    fan_out: usize,
    w: usize,
    b: usize,
}

/// An MLP whose tensors are named like torch's `nn.Sequential` of `Linear` and `ELU`:
/// `{prefix}.{2l}.weight` and `{prefix}.{2l}.bias` for layer `l`, so a state dict loads into
/// the reference's module unchanged.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mlp {
    layers: Vec<Layer>,
    base: usize,
    len: usize,
}

/// What a forward pass keeps for the backward, and the backward's scratch.
#[derive(Debug, Default)]
pub struct MlpCache {
    rows: usize,
    /// Output of each layer (after ELU for hidden layers).
    acts: Vec<Vec<f32>>,
    grad: Vec<f32>,
    grad_next: Vec<f32>,
}

impl MlpCache {
    /// The last forward pass's output, `[rows, out]`.
    #[must_use]
    pub fn output(&self) -> &[f32] {
        self.acts.last().map_or(&[], Vec::as_slice)
    }
}

impl Mlp {
    /// Registers the layers `dims[0] → dims[1] → … → dims[last]` in `layout` under `prefix`.
    pub fn register(layout: &mut ParamLayout, prefix: &str, dims: &[usize]) -> Self {
        let base = layout.len();
        let layers = dims
            .windows(2)
            .enumerate()
            .map(|(l, d)| {
                let w = layout.push(format!("{prefix}.{}.weight", 2 * l), vec![d[1], d[0]]) - base;
                let b = layout.push(format!("{prefix}.{}.bias", 2 * l), vec![d[1]]) - base;
                Layer { fan_in: d[0], fan_out: d[1], w, b }
            })
            .collect();
        Self { layers, base, len: layout.len() - base }
    }

    /// The block of the flat buffer this MLP owns.
    #[must_use]
    pub fn block(&self) -> std::ops::Range<usize> {
        self.base..self.base + self.len
    }

    /// Input width.
    #[must_use]
    pub fn fan_in(&self) -> usize {
        self.layers[0].fan_in
    }

    /// Output width.
    #[must_use]
    pub fn fan_out(&self) -> usize {
        self.layers.last().expect("an MLP has layers").fan_out
    }

    /// `(weight, fan_out, fan_in)` ranges within the block, for initialisation.
    pub fn weights(&self) -> impl Iterator<Item = (std::ops::Range<usize>, usize, usize)> + '_ {
        self.layers.iter().map(|l| (l.w..l.w + l.fan_out * l.fan_in, l.fan_out, l.fan_in))
    }

    /// Forward pass of `x` (`[rows, fan_in]`); the output stays in `cache`.
    pub fn forward(&self, p: &[f32], x: &[f32], rows: usize, cache: &mut MlpCache, par: Parallelism) {
        assert_eq!(x.len(), rows * self.fan_in(), "MLP input");
        cache.rows = rows;
        cache.acts.resize_with(self.layers.len(), Vec::new);
        let last = self.layers.len() - 1;
        for (l, layer) in self.layers.iter().enumerate() {
            let (done, rest) = cache.acts.split_at_mut(l);
            let input = if l == 0 { x } else { &done[l - 1] };
            let y = &mut rest[0];
            y.resize(rows * layer.fan_out, 0.0);
            fill_rows(y, &p[layer.b..layer.b + layer.fan_out]);
            let w = &p[layer.w..layer.w + layer.fan_out * layer.fan_in];
            linear_forward(y, input, w, (rows, layer.fan_out, layer.fan_in), par);
            if l < last {
                elu_forward(y);
            }
        }
    }

    /// Backward pass from `d_out` (`[rows, fan_out]`, the loss gradient of the last forward's
    /// output) into `grads` (this MLP's block; overwritten, or added to when `accumulate`).
    /// With `input_cols`, also writes the gradient of those input columns into `d_input`
    /// (`[rows, cols.len()]`).
    #[allow(clippy::too_many_arguments)] // one call site per network; a struct would only rename these
    pub fn backward(
        &self,
        p: &[f32],
        x: &[f32],
        cache: &mut MlpCache,
        d_out: &[f32],
        grads: &mut [f32],
        accumulate: bool,
        input_cols: Option<(std::ops::Range<usize>, &mut [f32])>,
        par: Parallelism,
    ) {
        let rows = cache.rows;
        assert_eq!(d_out.len(), rows * self.fan_out(), "MLP output gradient");
        assert_eq!(grads.len(), self.len, "MLP gradient block");
        cache.grad.clear();
        cache.grad.extend_from_slice(d_out);
        let last = self.layers.len() - 1;
        for (l, layer) in self.layers.iter().enumerate().rev() {
            let dims = (rows, layer.fan_out, layer.fan_in);
            if l < last {
                elu_backward(&mut cache.grad, &cache.acts[l]);
            }
            let input = if l == 0 { x } else { &cache.acts[l - 1] };
            let (dw, db) =
                (layer.w..layer.w + layer.fan_out * layer.fan_in, layer.b..layer.b + layer.fan_out);
            grad_weight(&mut grads[dw.clone()], &cache.grad, input, dims, accumulate, par);
            col_sums(&mut grads[db], &cache.grad, accumulate);
            if l > 0 {
                cache.grad_next.resize(rows * layer.fan_in, 0.0);
                grad_input(&mut cache.grad_next, &cache.grad, &p[dw], dims, 0..layer.fan_in, par);
                std::mem::swap(&mut cache.grad, &mut cache.grad_next);
            }
        }
        if let Some((cols, d_input)) = input_cols {
            // `cache.grad` now holds the first layer's pre-activation gradient.
            let first = self.layers[0];
            let w = &p[first.w..first.w + first.fan_out * first.fan_in];
            grad_input(d_input, &cache.grad, w, (rows, first.fan_out, first.fan_in), cols, par);
        }
    }
}
