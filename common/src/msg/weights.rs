//! [`WeightsMsg`]: one version of the policy's weights.

use safetensors::tensor::SafeTensors;

use super::MsgError;
use super::envelope::{Array, Envelope};

const SCHEMA: &str = "unidex.weights";

/// A policy version. The message is itself a safetensors file of the network's tensors
/// (names as the policy documents them) with `version`, `config` and `config_hash` in its
/// metadata, so a received message can be saved and opened in Python as it is, and a stateless
/// actor can build the network from the message alone.
#[derive(Clone, Debug, PartialEq)]
pub struct WeightsMsg {
    /// Monotonic version: the learner's update count.
    pub version: u64,
    /// The learner's configuration (JSON) the networks are built from.
    pub config: String,
    /// Hash of `config`; a reader checks it against the `config` it got.
    pub config_hash: String,
    /// The weights: a safetensors file (its own metadata is kept beside the message's).
    pub tensors: Vec<u8>,
}

impl WeightsMsg {
    /// The message bytes.
    pub fn encode(&self) -> Result<Vec<u8>, MsgError> {
        let st = SafeTensors::deserialize(&self.tensors)
            .map_err(|e| MsgError::Undecodable(format!("safetensors: {e}")))?;
        let (_, header) = SafeTensors::read_metadata(&self.tensors)
            .map_err(|e| MsgError::Undecodable(format!("safetensors: {e}")))?;
        let mut envelope = Envelope::new(SCHEMA);
        // The network's own metadata (its format tag) stays, so the message loads as it is.
        for (k, v) in header.metadata().iter().flatten() {
            if k != "schema" && k != "schema_version" {
                envelope = envelope.field(k, v);
            }
        }
        let mut envelope = envelope
            .field("version", self.version)
            .field("config", &self.config)
            .field("config_hash", &self.config_hash);
        for (name, view) in st.tensors() {
            let raw =
                Array::Raw { dtype: view.dtype(), shape: view.shape().to_vec(), data: view.data().to_vec() };
            envelope = envelope.array(&name, raw);
        }
        envelope.encode()
    }

    /// Reads a weights message; the tensors are the message bytes themselves.
    pub fn decode(bytes: &[u8]) -> Result<Self, MsgError> {
        let m = Envelope::open(bytes, SCHEMA)?;
        Ok(Self {
            version: m.field("version")?,
            config: m.field("config")?,
            config_hash: m.field("config_hash")?,
            tensors: bytes.to_vec(),
        })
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
        let msg = WeightsMsg { version: 3, config: "{}".into(), config_hash: "abc".into(), tensors: inner };
        let back = WeightsMsg::decode(&msg.encode().unwrap()).unwrap();
        assert_eq!((back.version, back.config_hash.as_str()), (3, "abc"));
        let st = SafeTensors::deserialize(&back.tensors).unwrap();
        assert_eq!(st.tensor("w").unwrap().shape(), &[2]);
        assert!(WeightsMsg::decode(&super::super::rollout::tests::chunk().encode().unwrap()).is_err());
    }
}
