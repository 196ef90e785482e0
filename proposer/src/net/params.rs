//! A model's parameters: named tensors over one flat `f32` buffer (the layout the policy
//! networks use, [`ParamLayout`]), each also a candle [`Var`] that autograd differentiates.
//! Adam steps the flat buffer and the variables are refreshed from it, so the optimiser and
//! its checkpoint are the learner's, not a second copy.

use std::collections::HashMap;

use candle_core::backprop::GradStore;
use candle_core::{Device, Tensor, Var};
use unidex_common::optim::{Adam, grad_norm};
use unidex_common::policy::PolicyError;
use unidex_common::policy::layout::{ParamLayout, Reader, layout_blobs, serialize};

use crate::ProposerError;

/// Every tensor of a model, in registration order.
#[derive(Debug)]
pub struct Params {
    layout: ParamLayout,
    values: Vec<f32>,
    vars: Vec<Var>,
    grads: Vec<f32>,
}

impl Default for Params {
    fn default() -> Self {
        Self::new()
    }
}

impl Params {
    /// No tensors yet.
    #[must_use]
    pub fn new() -> Self {
        Self { layout: ParamLayout::default(), values: Vec::new(), vars: Vec::new(), grads: Vec::new() }
    }

    /// Registers tensor `name` of `shape` with initial `values`; returns its variable.
    pub fn register(
        &mut self,
        name: String,
        shape: Vec<usize>,
        values: Vec<f32>,
    ) -> Result<Var, ProposerError> {
        assert_eq!(values.len(), shape.iter().product::<usize>(), "{name}: values for its shape");
        let var = Var::from_tensor(&Tensor::from_slice(&values, shape.as_slice(), &Device::Cpu)?)?;
        self.layout.push(name, shape);
        self.values.extend(values);
        self.grads.resize(self.values.len(), 0.0);
        self.vars.push(var.clone());
        Ok(var)
    }

    /// The tensors' names and shapes.
    #[must_use]
    pub fn layout(&self) -> &ParamLayout {
        &self.layout
    }

    /// Total parameters.
    #[must_use]
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Every value, in layout order.
    #[must_use]
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// Whether there are none.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// One Adam step from the gradients autograd left in `grads`, with torch-Adam's L2 weight
    /// decay (`weight_decay · θ` added to each gradient). Returns the gradient norm before
    /// decay. A non-finite gradient is refused and nothing changes.
    pub fn adam_step(
        &mut self,
        adam: &mut Adam,
        grads: &GradStore,
        lr: f32,
        weight_decay: f32,
    ) -> Result<f32, ProposerError> {
        for (spec, var) in self.layout.specs().iter().zip(&self.vars) {
            let out = &mut self.grads[spec.range()];
            match grads.get(var) {
                Some(g) => out.copy_from_slice(&g.flatten_all()?.to_vec1::<f32>()?),
                None => out.fill(0.0),
            }
        }
        let norm = grad_norm(&self.grads);
        if !norm.is_finite() {
            return Err(ProposerError::NonFiniteGradient { norm });
        }
        for (g, p) in self.grads.iter_mut().zip(&self.values) {
            *g += weight_decay * p;
        }
        adam.step(&mut self.values, &self.grads, lr, 1.0);
        self.refresh()?;
        Ok(norm)
    }

    /// Sets tensor `name` to `values` (a data-dependent initialisation).
    pub fn set(&mut self, name: &str, values: &[f32]) -> Result<(), ProposerError> {
        let Some(i) = self.layout.specs().iter().position(|s| s.name == name) else {
            return Err(ProposerError::InvalidParams {
                what: "params",
                problem: format!("no tensor {name:?}"),
            });
        };
        let spec = &self.layout.specs()[i];
        if values.len() != spec.len() {
            return Err(PolicyError::shape(
                name.to_owned(),
                format!("{:?}", spec.shape),
                values.len().to_string(),
            )
            .into());
        }
        self.values[spec.range()].copy_from_slice(values);
        self.vars[i].set(&Tensor::from_slice(values, spec.shape.as_slice(), &Device::Cpu)?)?;
        Ok(())
    }

    /// The weights as safetensors bytes, tensors by name, with `metadata`.
    pub fn to_safetensors(&self, metadata: HashMap<String, String>) -> Result<Vec<u8>, ProposerError> {
        Ok(serialize(&layout_blobs(&self.layout, &self.values, ""), metadata)?)
    }

    /// Replaces the weights from [`Self::to_safetensors`] bytes (every tensor present, by name
    /// and shape); returns the metadata. Nothing changes on error.
    pub fn load_safetensors(&mut self, bytes: &[u8]) -> Result<HashMap<String, String>, ProposerError> {
        let reader = Reader::new(bytes)?;
        let mut values = vec![0.0; self.values.len()];
        reader.layout_into(&self.layout, &mut values, "")?;
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(PolicyError::Safetensors {
                what: "weights".into(),
                reason: format!("element {i} is not finite"),
            }
            .into());
        }
        self.values = values;
        self.refresh()?;
        Ok(reader.metadata)
    }

    fn refresh(&self) -> Result<(), ProposerError> {
        for (spec, var) in self.layout.specs().iter().zip(&self.vars) {
            var.set(&Tensor::from_slice(&self.values[spec.range()], spec.shape.as_slice(), &Device::Cpu)?)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Adam on `(w − 3)²` walks w to 3; the weights survive a round trip; a NaN gradient is
    /// refused and changes nothing.
    #[test]
    fn adam_steps_the_variables_and_refuses_a_nan_gradient() {
        let mut store = Params::new();
        let w = store.register("w".into(), vec![1], vec![0.0]).unwrap();
        let mut adam = Adam::new(1, 0.9, 0.999, 1e-8);
        for _ in 0..300 {
            let loss = (w.as_tensor() - 3.0).unwrap().sqr().unwrap().sum_all().unwrap();
            store.adam_step(&mut adam, &loss.backward().unwrap(), 0.05, 0.0).unwrap();
        }
        let value = w.as_tensor().to_vec1::<f32>().unwrap()[0];
        assert!((value - 3.0).abs() < 0.05, "{value}");

        let bytes = store.to_safetensors(HashMap::from([("k".into(), "v".into())])).unwrap();
        let nan = (w.as_tensor() * f64::NAN).unwrap().sum_all().unwrap();
        let err = store.adam_step(&mut adam, &nan.backward().unwrap(), 0.05, 0.0).unwrap_err();
        assert!(err.to_string().contains("not finite"), "{err}");
        assert_eq!(w.as_tensor().to_vec1::<f32>().unwrap()[0], value);

        let mut other = Params::new();
        let v = other.register("w".into(), vec![1], vec![-1.0]).unwrap();
        assert_eq!(other.load_safetensors(&bytes).unwrap()["k"], "v");
        assert_eq!(v.as_tensor().to_vec1::<f32>().unwrap()[0], value);
        let mut wrong = Params::new();
        wrong.register("w".into(), vec![2], vec![0.0; 2]).unwrap();
        assert!(wrong.load_safetensors(&bytes).unwrap_err().to_string().contains("shape"));
    }
}
