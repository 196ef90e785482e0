//! [`WeightsMsg`]: one version of the policy's weights.

use safetensors::tensor::SafeTensors;

use super::envelope::{Array, Envelope};
use super::MsgError;

const SCHEMA: &str = "unidex.weights";

/// A policy version. The message is itself a safetensors file of the network's tensors
/// (names as the policy documents them) with `version` and `config_hash` in its metadata,
/// so a received message can be saved and opened in Python as it is.
#[derive(Clone, Debug, PartialEq)]
pub struct WeightsMsg {
    /// Monotonic version: the learner's update count.
    pub version: u64,
    /// Hash of the network and observation configuration the weights belong to; an actor
    /// whose own configuration hashes differently refuses them.
    pub config_hash: String,
    /// The weights: a safetensors file (its own metadata, if any, is dropped on encode).
    pub tensors: Vec<u8>,
}

impl WeightsMsg {
    /// The message bytes.
    pub fn encode(&self) -> Result<Vec<u8>, MsgError> {
        let st = SafeTensors::deserialize(&self.tensors).map_err(|e| MsgError::Undecodable(e.to_string()))?;
        let mut envelope =
            Envelope::new(SCHEMA).field("version", self.version).field("config_hash", &self.config_hash);
        for (name, view) in st.tensors() {
            if view.dtype() != safetensors::Dtype::F32 {
                return Err(MsgError::Shape {
                    schema: SCHEMA,
                    tensor: name,
                    expected: "F32".into(),
                    found: format!("{:?}", view.dtype()),
                });
            }
            let shape = view.shape().to_vec();
            let data = view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
            envelope = envelope.array(&name, Array::F32 { shape, data });
        }
        envelope.encode()
    }

    /// Reads a weights message; the tensors are the message bytes themselves.
    pub fn decode(bytes: &[u8]) -> Result<Self, MsgError> {
        let m = Envelope::open(bytes, SCHEMA)?;
        Ok(Self { version: m.field("version")?, config_hash: m.field("config_hash")?, tensors: bytes.to_vec() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_stays_a_safetensors_file() {
        let inner = Envelope::new("x")
            .array("w", Array::F32 { shape: vec![2], data: vec![0.25, -1.0] })
            .encode()
            .unwrap();
        let msg = WeightsMsg { version: 3, config_hash: "abc".into(), tensors: inner };
        let back = WeightsMsg::decode(&msg.encode().unwrap()).unwrap();
        assert_eq!((back.version, back.config_hash.as_str()), (3, "abc"));
        let st = SafeTensors::deserialize(&back.tensors).unwrap();
        assert_eq!(st.tensor("w").unwrap().shape(), &[2]);
        assert!(WeightsMsg::decode(&super::super::rollout::tests::chunk().encode().unwrap()).is_err());
    }
}
