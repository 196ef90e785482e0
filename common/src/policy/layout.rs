//! Named tensors over one flat `f32` buffer: the layout the networks, the gradients and Adam's
//! moments share, orthogonal initialisation, and safetensors bytes.

use std::collections::HashMap;

use rand::Rng;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use super::PolicyError;

/// One named tensor: `shape` elements starting at `offset` in the flat buffer.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParamSpec {
    /// Stable name, e.g. `actor.0.weight`.
    pub name: String,
    /// Row-major shape.
    pub shape: Vec<usize>,
    /// First element in the flat buffer.
    pub offset: usize,
}

impl ParamSpec {
    /// Elements in the tensor.
    #[must_use]
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether the tensor is empty.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The element range in the flat buffer.
    #[must_use]
    pub fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.len()
    }
}

/// The ordered list of a model's tensors.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ParamLayout {
    specs: Vec<ParamSpec>,
    len: usize,
}

impl ParamLayout {
    /// Appends a tensor and returns its offset.
    pub fn push(&mut self, name: String, shape: Vec<usize>) -> usize {
        let offset = self.len;
        let spec = ParamSpec { name, shape, offset };
        self.len += spec.len();
        self.specs.push(spec);
        offset
    }

    /// Total elements.
    #[must_use]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the layout holds no elements.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The tensors, in buffer order.
    #[must_use]
    pub fn specs(&self) -> &[ParamSpec] {
        &self.specs
    }
}

/// Fills `w` (`[rows, cols]`) with a random orthogonal matrix times `gain` (torch's
/// `orthogonal_`: rows or columns orthonormal, whichever are fewer, by Gram–Schmidt in f64).
pub fn orthogonal(w: &mut [f32], rows: usize, cols: usize, gain: f32, rng: &mut impl Rng) {
    let (count, len) = (rows.min(cols), rows.max(cols));
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(count);
    while basis.len() < count {
        let mut v: Vec<f64> = (0..len).map(|_| normal(rng)).collect();
        for b in &basis {
            let dot: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
            v.iter_mut().zip(b).for_each(|(x, y)| *x -= dot * y);
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-6 {
            v.iter_mut().for_each(|x| *x /= norm);
            basis.push(v);
        }
    }
    for (i, b) in basis.iter().enumerate() {
        for (j, &x) in b.iter().enumerate() {
            // Fewer rows: row i is basis vector i; fewer columns: column i is.
            let at = if rows <= cols { i * cols + j } else { j * cols + i };
            w[at] = (x * f64::from(gain)) as f32;
        }
    }
}

/// A standard normal sample (Box–Muller).
pub fn normal(rng: &mut impl Rng) -> f64 {
    let u: f64 = 1.0 - rng.random::<f64>();
    let v: f64 = rng.random::<f64>();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// A tensor to be written: its name, dtype, shape and little-endian bytes.
pub struct Blob {
    /// Tensor name.
    pub name: String,
    /// Element type.
    pub dtype: Dtype,
    /// Shape.
    pub shape: Vec<usize>,
    /// Little-endian element bytes.
    pub bytes: Vec<u8>,
}

impl Blob {
    /// An f32 tensor.
    pub fn f32(name: String, shape: Vec<usize>, data: &[f32]) -> Self {
        Self { name, dtype: Dtype::F32, shape, bytes: data.iter().flat_map(|x| x.to_le_bytes()).collect() }
    }

    /// An f64 tensor.
    pub fn f64(name: String, shape: Vec<usize>, data: &[f64]) -> Self {
        Self { name, dtype: Dtype::F64, shape, bytes: data.iter().flat_map(|x| x.to_le_bytes()).collect() }
    }
}

/// Blobs for every tensor of `layout` over `data`, names prefixed with `prefix`.
pub fn layout_blobs(layout: &ParamLayout, data: &[f32], prefix: &str) -> Vec<Blob> {
    layout
        .specs()
        .iter()
        .map(|s| Blob::f32(format!("{prefix}{}", s.name), s.shape.clone(), &data[s.range()]))
        .collect()
}

/// Serialises blobs (and string metadata) as safetensors bytes.
pub fn serialize(blobs: &[Blob], metadata: HashMap<String, String>) -> Result<Vec<u8>, PolicyError> {
    let views = blobs
        .iter()
        .map(|b| {
            TensorView::new(b.dtype, b.shape.clone(), &b.bytes)
                .map(|v| (b.name.clone(), v))
                .map_err(|e| PolicyError::Safetensors { what: b.name.clone(), reason: e.to_string() })
        })
        .collect::<Result<Vec<_>, _>>()?;
    safetensors::tensor::serialize(views, Some(metadata))
        .map_err(|e| PolicyError::Safetensors { what: "serialise".into(), reason: e.to_string() })
}

/// Decoded safetensors bytes with typed, shape-checked reads.
pub struct Reader<'a> {
    st: SafeTensors<'a>,
    /// The file's string metadata.
    pub metadata: HashMap<String, String>,
}

impl<'a> Reader<'a> {
    /// Decodes `bytes`; refuses what is not safetensors.
    pub fn new(bytes: &'a [u8]) -> Result<Self, PolicyError> {
        let bad = |reason: String| PolicyError::Safetensors { what: "header".into(), reason };
        let (_, meta) = SafeTensors::read_metadata(bytes).map_err(|e| bad(e.to_string()))?;
        let metadata = meta.metadata().clone().unwrap_or_default();
        let st = SafeTensors::deserialize(bytes).map_err(|e| bad(e.to_string()))?;
        Ok(Self { st, metadata })
    }

    fn view(&self, name: &str, dtype: Dtype, shape: &[usize]) -> Result<TensorView<'a>, PolicyError> {
        let view = self.st.tensor(name).map_err(|e| PolicyError::Safetensors {
            what: format!("tensor {name:?}"),
            reason: e.to_string(),
        })?;
        if view.dtype() != dtype {
            return Err(PolicyError::Safetensors {
                what: format!("tensor {name:?}"),
                reason: format!("dtype {:?}, expected {dtype:?}", view.dtype()),
            });
        }
        if view.shape() != shape {
            return Err(PolicyError::shape(
                format!("tensor {name:?}"),
                format!("{shape:?}"),
                format!("{:?}", view.shape()),
            ));
        }
        Ok(view)
    }

    /// Reads `name` (F32, `shape`) into `out`.
    pub fn f32_into(&self, name: &str, shape: &[usize], out: &mut [f32]) -> Result<(), PolicyError> {
        let view = self.view(name, Dtype::F32, shape)?;
        for (o, b) in out.iter_mut().zip(view.data().chunks_exact(4)) {
            *o = f32::from_le_bytes(b.try_into().expect("4 bytes"));
        }
        Ok(())
    }

    /// Reads `name` (F64, `shape`).
    pub fn f64(&self, name: &str, shape: &[usize]) -> Result<Vec<f64>, PolicyError> {
        let view = self.view(name, Dtype::F64, shape)?;
        Ok(view.data().chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))).collect())
    }

    /// Reads every tensor of `layout` (names prefixed with `prefix`) into `data`.
    pub fn layout_into(
        &self,
        layout: &ParamLayout,
        data: &mut [f32],
        prefix: &str,
    ) -> Result<(), PolicyError> {
        for s in layout.specs() {
            self.f32_into(&format!("{prefix}{}", s.name), &s.shape, &mut data[s.range()])?;
        }
        Ok(())
    }

    /// A metadata entry parsed as `T`.
    pub fn meta<T: std::str::FromStr>(&self, key: &str) -> Result<T, PolicyError> {
        self.metadata.get(key).and_then(|v| v.parse().ok()).ok_or_else(|| PolicyError::Safetensors {
            what: format!("metadata {key:?}"),
            reason: "missing or unparsable".into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn orthogonal_rows_and_columns() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (rows, cols) in [(4, 9), (9, 4), (5, 5)] {
            let mut w = vec![0.0f32; rows * cols];
            orthogonal(&mut w, rows, cols, 2.0, &mut rng);
            let few = rows.min(cols);
            for a in 0..few {
                for b in 0..few {
                    let dot: f32 = if rows <= cols {
                        (0..cols).map(|j| w[a * cols + j] * w[b * cols + j]).sum()
                    } else {
                        (0..rows).map(|i| w[i * cols + a] * w[i * cols + b]).sum()
                    };
                    let want = if a == b { 4.0 } else { 0.0 };
                    assert!((dot - want).abs() < 1e-4, "{rows}x{cols}: {dot}");
                }
            }
        }
    }
}
