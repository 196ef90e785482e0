//! The binary envelope: a safetensors file whose string metadata carries `schema` and
//! `schema_version` beside the message's own fields, and whose tensors are its arrays.

use std::collections::{BTreeMap, HashMap};
use std::str::FromStr;

pub use safetensors::tensor::Dtype;
use safetensors::tensor::{SafeTensors, TensorView};

use super::{MsgError, SCHEMA_VERSION};

/// One array of a message: element type, shape and row-major data.
#[derive(Clone, Debug, PartialEq)]
pub enum Array {
    /// 32-bit floats.
    F32 {
        /// Dimensions.
        shape: Vec<usize>,
        /// `shape.iter().product()` values, row-major.
        data: Vec<f32>,
    },
    /// Bytes (flags: 0 or 1).
    U8 {
        /// Dimensions.
        shape: Vec<usize>,
        /// Values, row-major.
        data: Vec<u8>,
    },
    /// 32-bit unsigned integers (indices, ids).
    U32 {
        /// Dimensions.
        shape: Vec<usize>,
        /// Values, row-major.
        data: Vec<u32>,
    },
    /// Any safetensors element type, as little-endian bytes (passed through unread).
    Raw {
        /// Element type.
        dtype: Dtype,
        /// Dimensions.
        shape: Vec<usize>,
        /// The bytes.
        data: Vec<u8>,
    },
}

impl Array {
    fn dtype(&self) -> Dtype {
        match self {
            Self::F32 { .. } => Dtype::F32,
            Self::U8 { .. } => Dtype::U8,
            Self::U32 { .. } => Dtype::U32,
            Self::Raw { dtype, .. } => *dtype,
        }
    }

    fn shape(&self) -> &[usize] {
        match self {
            Self::F32 { shape, .. }
            | Self::U8 { shape, .. }
            | Self::U32 { shape, .. }
            | Self::Raw { shape, .. } => shape,
        }
    }

    /// Little-endian bytes, as safetensors stores them.
    fn bytes(&self) -> Vec<u8> {
        match self {
            Self::F32 { data, .. } => data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            Self::U8 { data, .. } | Self::Raw { data, .. } => data.clone(),
            Self::U32 { data, .. } => data.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }
}

/// A message being written: its schema, metadata fields and arrays.
#[derive(Debug)]
pub struct Envelope {
    schema: &'static str,
    meta: BTreeMap<String, String>,
    arrays: Vec<(String, Array)>,
}

impl Envelope {
    /// An empty message of `schema` (e.g. `unidex.rollout`) at [`SCHEMA_VERSION`].
    pub fn new(schema: &'static str) -> Self {
        let mut meta = BTreeMap::new();
        meta.insert("schema".to_owned(), schema.to_owned());
        meta.insert("schema_version".to_owned(), SCHEMA_VERSION.to_string());
        Self { schema, meta, arrays: Vec::new() }
    }

    /// Adds a metadata field.
    #[must_use]
    pub fn field(mut self, name: &str, value: impl ToString) -> Self {
        self.meta.insert(name.to_owned(), value.to_string());
        self
    }

    /// Adds an array.
    #[must_use]
    pub fn array(mut self, name: &str, array: Array) -> Self {
        self.arrays.push((name.to_owned(), array));
        self
    }

    /// The metadata so far (schema, version and fields), for a safetensors file written by
    /// another serialiser that carries this message's envelope (the weights).
    pub(crate) fn into_metadata(self) -> std::collections::HashMap<String, String> {
        self.meta.into_iter().collect()
    }

    /// The safetensors bytes. Fails only if an array's data does not fill its shape.
    pub fn encode(self) -> Result<Vec<u8>, MsgError> {
        let bytes: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> =
            self.arrays.into_iter().map(|(n, a)| (n, a.dtype(), a.shape().to_vec(), a.bytes())).collect();
        let views = bytes
            .iter()
            .map(|(name, dtype, shape, data)| {
                TensorView::new(*dtype, shape.clone(), data).map(|v| (name.as_str(), v)).map_err(|e| {
                    MsgError::Shape {
                        schema: self.schema,
                        tensor: name.clone(),
                        expected: format!("{shape:?}"),
                        found: e.to_string(),
                    }
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let meta: HashMap<String, String> = self.meta.into_iter().collect();
        safetensors::serialize(views, Some(meta))
            .map_err(|e| MsgError::Undecodable(format!("safetensors: {e}")))
    }

    /// Opens `bytes` as a message of `schema`: refuses anything that is not safetensors, of
    /// another schema, or of another schema version.
    pub fn open<'a>(bytes: &'a [u8], schema: &'static str) -> Result<Opened<'a>, MsgError> {
        Self::open_with(bytes, schema, false)
    }

    /// As [`Self::open`], except that a file naming neither a schema nor a version is read as
    /// `schema` at this version: for queries from clients that write plain safetensors.
    pub fn open_unlabelled<'a>(bytes: &'a [u8], schema: &'static str) -> Result<Opened<'a>, MsgError> {
        Self::open_with(bytes, schema, true)
    }

    fn open_with<'a>(
        bytes: &'a [u8],
        schema: &'static str,
        unlabelled: bool,
    ) -> Result<Opened<'a>, MsgError> {
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| MsgError::Undecodable(format!("safetensors: {e}")))?;
        let mut meta = header.metadata().clone().unwrap_or_default();
        if unlabelled && !meta.contains_key("schema") && !meta.contains_key("schema_version") {
            meta.insert("schema".to_owned(), schema.to_owned());
            meta.insert("schema_version".to_owned(), SCHEMA_VERSION.to_string());
        }
        let found = meta.get("schema").cloned().unwrap_or_default();
        if found != schema {
            return Err(MsgError::Foreign { expected: schema, found });
        }
        let version = meta.get("schema_version").cloned().unwrap_or_default();
        if version != SCHEMA_VERSION.to_string() {
            return Err(MsgError::Version { schema, found: version, expected: SCHEMA_VERSION });
        }
        let tensors = SafeTensors::deserialize(bytes)
            .map_err(|e| MsgError::Undecodable(format!("safetensors: {e}")))?;
        Ok(Opened { schema, meta, tensors })
    }
}

/// A message that passed the schema checks, ready to read fields and arrays from.
pub struct Opened<'a> {
    schema: &'static str,
    meta: HashMap<String, String>,
    tensors: SafeTensors<'a>,
}

impl Opened<'_> {
    /// A metadata field, parsed.
    pub fn field<T: FromStr>(&self, name: &str) -> Result<T, MsgError> {
        self.meta
            .get(name)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| MsgError::Field { schema: self.schema, field: name.to_owned() })
    }

    /// A metadata field holding JSON.
    pub fn json<T: serde::de::DeserializeOwned>(&self, name: &str) -> Result<T, MsgError> {
        self.meta
            .get(name)
            .and_then(|v| serde_json::from_str(v).ok())
            .ok_or_else(|| MsgError::Field { schema: self.schema, field: name.to_owned() })
    }

    /// A metadata field holding JSON, or `T::default()` where the writer had none: for fields
    /// added within a schema version, which a reader that predates them skips unread.
    pub fn json_or_default<T: serde::de::DeserializeOwned + Default>(
        &self,
        name: &str,
    ) -> Result<T, MsgError> {
        if self.meta.contains_key(name) { self.json(name) } else { Ok(T::default()) }
    }

    /// The f32 array `name`, which must have shape `shape`; refuses non-finite values.
    pub fn f32s(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, MsgError> {
        let data = self.raw(name, Dtype::F32, shape)?;
        let values: Vec<f32> =
            data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(MsgError::NonFinite { schema: self.schema, tensor: name.to_owned(), index });
        }
        Ok(values)
    }

    /// The u8 array `name` of shape `shape`.
    pub fn u8s(&self, name: &str, shape: &[usize]) -> Result<Vec<u8>, MsgError> {
        Ok(self.raw(name, Dtype::U8, shape)?.to_vec())
    }

    /// The u32 array `name` of shape `shape`.
    pub fn u32s(&self, name: &str, shape: &[usize]) -> Result<Vec<u32>, MsgError> {
        let data = self.raw(name, Dtype::U32, shape)?;
        Ok(data.chunks_exact(4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect())
    }

    /// The shape of array `name`.
    pub fn shape(&self, name: &str) -> Result<Vec<usize>, MsgError> {
        self.tensors
            .tensor(name)
            .map(|t| t.shape().to_vec())
            .map_err(|_| MsgError::Field { schema: self.schema, field: name.to_owned() })
    }

    fn raw(&self, name: &str, dtype: Dtype, shape: &[usize]) -> Result<&[u8], MsgError> {
        let view = self
            .tensors
            .tensor(name)
            .map_err(|_| MsgError::Field { schema: self.schema, field: name.to_owned() })?;
        if view.dtype() != dtype || view.shape() != shape {
            return Err(MsgError::Shape {
                schema: self.schema,
                tensor: name.to_owned(),
                expected: format!("{dtype:?} {shape:?}"),
                found: format!("{:?} {:?}", view.dtype(), view.shape()),
            });
        }
        Ok(view.data())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<u8> {
        Envelope::new("unidex.test")
            .field("count", 3)
            .array("x", Array::F32 { shape: vec![2, 2], data: vec![1.0, -2.0, 3.5, 0.0] })
            .array("flags", Array::U8 { shape: vec![2], data: vec![0, 1] })
            .encode()
            .unwrap()
    }

    #[test]
    fn round_trips_fields_and_arrays() {
        let bytes = sample();
        let m = Envelope::open(&bytes, "unidex.test").unwrap();
        assert_eq!(m.field::<u32>("count").unwrap(), 3);
        assert_eq!(m.f32s("x", &[2, 2]).unwrap(), vec![1.0, -2.0, 3.5, 0.0]);
        assert_eq!(m.u8s("flags", &[2]).unwrap(), vec![0, 1]);
        assert!(matches!(m.f32s("x", &[4]), Err(MsgError::Shape { .. })));
        assert!(matches!(m.f32s("nope", &[1]), Err(MsgError::Field { .. })));
    }

    #[test]
    fn a_json_field_added_later_reads_as_its_default_where_absent() {
        let bytes =
            Envelope::new("unidex.test").field("later", "[1,2]").field("broken", "[1,").encode().unwrap();
        let m = Envelope::open(&bytes, "unidex.test").unwrap();
        assert_eq!(m.json_or_default::<Vec<u32>>("later").unwrap(), vec![1, 2]);
        assert_eq!(m.json_or_default::<Vec<u32>>("absent").unwrap(), Vec::<u32>::new());
        let e = m.json_or_default::<Vec<u32>>("broken").unwrap_err();
        assert!(e.to_string().contains("broken"), "a present but malformed field is an error: {e}");
    }

    #[test]
    fn foreign_old_and_garbage_messages_are_refused() {
        let bytes = sample();
        assert!(matches!(Envelope::open(&bytes, "unidex.rollout"), Err(MsgError::Foreign { .. })));
        let old = Envelope::new("unidex.test").field("schema_version", 0).encode().unwrap();
        let e = Envelope::open(&old, "unidex.test").err().unwrap();
        assert!(e.to_string().contains("schema version 0"), "{e}");
        assert!(matches!(Envelope::open(b"hello", "unidex.test"), Err(MsgError::Undecodable(_))));
        assert!(matches!(
            Envelope::open(&bytes[..bytes.len() - 3], "unidex.test"),
            Err(MsgError::Undecodable(_))
        ));
    }

    #[test]
    fn non_finite_values_are_named() {
        let bytes = Envelope::new("unidex.test")
            .array("x", Array::F32 { shape: vec![3], data: vec![1.0, f32::NAN, 0.0] })
            .encode()
            .unwrap();
        let e = Envelope::open(&bytes, "unidex.test").unwrap().f32s("x", &[3]).unwrap_err();
        assert!(matches!(e, MsgError::NonFinite { index: 1, .. }), "{e}");
    }
}
