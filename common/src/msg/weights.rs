//! [`WeightsMsg`]: one version of the policy's weights.

use super::MsgError;
use super::envelope::Envelope;
use crate::policy::{ActorCritic, PpoConfig};

const SCHEMA: &str = "unidex.weights";

/// A policy version. The message is itself the network's safetensors file (tensor names as
/// the policy documents them) with `version`, `config` and `config_hash` in its metadata
/// beside the network's own, so a received message can be saved and opened in Python as it
/// is, and a stateless actor can build the network from the message alone.
#[derive(Clone, Debug, PartialEq)]
pub struct WeightsMsg {
    /// Monotonic version: the learner's update count.
    pub version: u64,
    /// The learner's configuration (JSON) the networks are built from; read it with
    /// [`WeightsMsg::config`].
    pub config: String,
    /// [`PpoConfig::hash`] of `config`: equal hashes, equal networks, so a reader that holds
    /// weights of this hash need not parse `config` again.
    pub config_hash: String,
    /// The message bytes: the weights as a safetensors file that
    /// [`ActorCritic::load_safetensors`] reads.
    pub tensors: Vec<u8>,
}

impl WeightsMsg {
    /// The message of `policy`'s weights at `version`, trained under `config`: the network
    /// serialised once, with the envelope in its metadata.
    pub fn encode(policy: &ActorCritic, version: u64, config: &PpoConfig) -> Result<Vec<u8>, MsgError> {
        let json = serde_json::to_string(config)
            .map_err(|e| MsgError::Field { schema: SCHEMA, field: format!("config ({e})") })?;
        let envelope = Envelope::new(SCHEMA)
            .field("version", version)
            .field("config", json)
            .field("config_hash", config.hash());
        policy
            .to_safetensors_with(envelope.into_metadata())
            .map_err(|e| MsgError::Undecodable(format!("the policy's weights: {e}")))
    }

    /// Reads a weights message's envelope; the tensors are the message bytes themselves.
    pub fn decode(bytes: &[u8]) -> Result<Self, MsgError> {
        let m = Envelope::open(bytes, SCHEMA)?;
        Ok(Self {
            version: m.field("version")?,
            config: m.field("config")?,
            config_hash: m.field("config_hash")?,
            tensors: bytes.to_vec(),
        })
    }

    /// The configuration the weights were trained under, checked against its hash.
    pub fn config(&self) -> Result<PpoConfig, MsgError> {
        let bad = |problem: String| MsgError::Field { schema: SCHEMA, field: format!("config ({problem})") };
        let config: PpoConfig = serde_json::from_str(&self.config).map_err(|e| bad(e.to_string()))?;
        if config.hash() != self.config_hash {
            return Err(bad(format!("its hash is {}, the message says {}", config.hash(), self.config_hash)));
        }
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use safetensors::tensor::SafeTensors;

    use super::*;
    use crate::policy::PolicyDims;

    #[test]
    fn round_trips_and_stays_a_loadable_safetensors_file() {
        let config = PpoConfig::preset("smoke").unwrap();
        let policy = ActorCritic::new(&config, PolicyDims { state: 5, action: 3 }, 1);
        let bytes = WeightsMsg::encode(&policy, 3, &config).unwrap();
        let back = WeightsMsg::decode(&bytes).unwrap();
        assert_eq!((back.version, back.config_hash.as_str()), (3, config.hash().as_str()));
        assert_eq!(back.config().unwrap(), config);
        assert!(SafeTensors::deserialize(&back.tensors).unwrap().tensor("log_std").is_ok());
        let mut other = ActorCritic::new(&config, PolicyDims { state: 5, action: 3 }, 2);
        other.load_safetensors(&back.tensors).unwrap();
        assert_eq!(other.params(), policy.params());
        assert!(WeightsMsg::decode(&super::super::rollout::tests::chunk().encode().unwrap()).is_err());
    }

    #[test]
    fn a_config_that_does_not_match_its_hash_is_refused() {
        let config = PpoConfig::preset("smoke").unwrap();
        let policy = ActorCritic::new(&config, PolicyDims { state: 5, action: 3 }, 1);
        let mut msg = WeightsMsg::decode(&WeightsMsg::encode(&policy, 1, &config).unwrap()).unwrap();
        assert!(msg.config.contains("\"gamma\":0.96"), "{}", msg.config);
        msg.config = msg.config.replace("\"gamma\":0.96", "\"gamma\":0.5");
        assert!(msg.config().unwrap_err().to_string().contains("hash"));
    }
}
