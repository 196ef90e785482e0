//! Every hyper-parameter of the PPO teacher, named once, and the three presets.
//!
//! The `paper` values are UniDexGrasp's Table 3 and the released code's `cfg/ppo/config.yaml`
//! (where Table 3 prints "desired KL 0.16" the code uses 0.016; we follow the code).

use serde::{Deserialize, Serialize};

use super::PolicyError;
use crate::env::ObsConfig;

/// The names [`PpoConfig::preset`] accepts.
pub const PRESETS: [&str; 3] = ["paper", "cpu", "smoke"];

/// PPO's hyper-parameters and the network sizes. The only source of these numbers: a learner
/// logs it at start-up and stores it (and [`PpoConfig::hash`]) with every checkpoint and weights
/// message.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Which preset these values started from. Default `"paper"`.
    pub preset: String,
    /// Discount factor γ. Default 0.96.
    pub gamma: f32,
    /// GAE λ. Default 0.95.
    pub gae_lambda: f32,
    /// Environment steps per rollout chunk and env (the horizon). Default 8.
    pub horizon: usize,
    /// Samples (steps × envs, over all actors) gathered before each update. Default 8192
    /// (the reference's 1024 envs × 8 steps would be 8192 × 8; a CPU run cannot wait that long).
    pub samples_per_update: usize,
    /// Passes over each batch. Default 5.
    pub epochs: usize,
    /// Minibatches per pass. Default 4.
    pub minibatches: usize,
    /// PPO ratio clip ε. Default 0.2.
    pub clip_range: f32,
    /// The ratio is taken against the policy as each update begins (the proximal policy), and a
    /// sample's weight is its proximal/behaviour probability ratio truncated at this value: the
    /// actors' weights may be versions old and their observation statistics older (decoupled
    /// PPO, Hilton et al. 2021). Default 1.0.
    pub max_behaviour_weight: f32,
    /// Initial Adam learning rate. Default 3e-4.
    pub learning_rate: f32,
    /// KL-adaptive learning rate: the target KL per minibatch, or `None` for a fixed rate.
    /// Default `Some(0.016)`.
    pub desired_kl: Option<f32>,
    /// Factor the adaptive schedule divides or multiplies the rate by. Default 1.5.
    pub lr_factor: f32,
    /// Lower clamp of the adaptive rate. Default 1e-5 (the reference code's bound).
    pub lr_min: f32,
    /// Upper clamp of the adaptive rate. Default 1e-2.
    pub lr_max: f32,
    /// Weight of the value loss. Default 1.0.
    pub value_coef: f32,
    /// Clip the value loss around the old values by `clip_range` (the reference's default).
    /// Default true.
    pub clip_value_loss: bool,
    /// Weight of the entropy bonus. Default 0.0 (Table 3).
    pub entropy_coef: f32,
    /// Global gradient-norm clip. Default 1.0.
    pub max_grad_norm: f32,
    /// Initial action noise standard deviation (the log-std starts at its log). Default 0.8.
    pub init_noise_std: f32,
    /// Normalised observations are clipped to ±this. Default 5.0.
    pub clip_observations: f32,
    /// Actions sent to the environment are clipped to ±this. Default 1.0.
    pub clip_actions: f32,
    /// Adam β₁. Default 0.9.
    pub adam_beta1: f32,
    /// Adam β₂. Default 0.999.
    pub adam_beta2: f32,
    /// Adam ε. Default 1e-8.
    pub adam_eps: f32,
    /// Network sizes.
    pub net: NetConfig,
}

/// The actor–critic's sizes.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NetConfig {
    /// Actor MLP hidden widths (ELU). Default (1024, 1024, 512, 512).
    pub actor_hidden: Vec<usize>,
    /// Critic MLP hidden widths (ELU). Default (1024, 1024, 512, 512).
    pub critic_hidden: Vec<usize>,
    /// PointNet per-point MLP widths; the last is the feature size. Default (1024, 512, 64).
    pub pointnet: Vec<usize>,
    /// Object cloud points fed to the PointNet; 0 turns the PointNet off. Default 2048.
    pub cloud_points: usize,
}

impl Default for NetConfig {
    fn default() -> Self {
        Self {
            actor_hidden: vec![1024, 1024, 512, 512],
            critic_hidden: vec![1024, 1024, 512, 512],
            pointnet: vec![1024, 512, 64],
            cloud_points: 2048,
        }
    }
}

impl NetConfig {
    /// Width of the PointNet feature appended to the state (0 when the PointNet is off).
    #[must_use]
    pub fn feature_dim(&self) -> usize {
        if self.cloud_points == 0 { 0 } else { self.pointnet.last().copied().unwrap_or(0) }
    }

    /// The observation these networks read: `task`'s, with the object cloud on exactly when
    /// the PointNet is, at its size.
    #[must_use]
    pub fn observation(&self, task: &ObsConfig) -> ObsConfig {
        ObsConfig { point_cloud: self.cloud_points > 0, cloud_points: self.cloud_points, ..task.clone() }
    }
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            preset: "paper".into(),
            gamma: 0.96,
            gae_lambda: 0.95,
            horizon: 8,
            samples_per_update: 8192,
            epochs: 5,
            minibatches: 4,
            clip_range: 0.2,
            max_behaviour_weight: 1.0,
            learning_rate: 3e-4,
            desired_kl: Some(0.016),
            lr_factor: 1.5,
            lr_min: 1e-5,
            lr_max: 1e-2,
            value_coef: 1.0,
            clip_value_loss: true,
            entropy_coef: 0.0,
            max_grad_norm: 1.0,
            init_noise_std: 0.8,
            clip_observations: 5.0,
            clip_actions: 1.0,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_eps: 1e-8,
            net: NetConfig::default(),
        }
    }
}

impl PpoConfig {
    /// The paper's networks and hyper-parameters.
    #[must_use]
    pub fn paper() -> Self {
        Self::default()
    }

    /// Two-core training: the paper's hyper-parameters, narrower networks, 256 cloud points.
    #[must_use]
    pub fn cpu() -> Self {
        Self {
            preset: "cpu".into(),
            samples_per_update: 2048,
            net: NetConfig {
                actor_hidden: vec![256, 256, 128],
                critic_hidden: vec![256, 256, 128],
                pointnet: vec![128, 64, 32],
                cloud_points: 256,
            },
            ..Self::default()
        }
    }

    /// Tiny networks for tests and smoke runs: an update takes well under a second.
    #[must_use]
    pub fn smoke() -> Self {
        Self {
            preset: "smoke".into(),
            samples_per_update: 64,
            epochs: 2,
            minibatches: 2,
            net: NetConfig {
                actor_hidden: vec![64, 64],
                critic_hidden: vec![64, 64],
                pointnet: vec![32, 16],
                cloud_points: 64,
            },
            ..Self::default()
        }
    }

    /// The preset called `name` (one of [`PRESETS`]).
    pub fn preset(name: &str) -> Result<Self, PolicyError> {
        match name {
            "paper" => Ok(Self::paper()),
            "cpu" => Ok(Self::cpu()),
            "smoke" => Ok(Self::smoke()),
            _ => Err(PolicyError::UnknownPreset(name.to_owned())),
        }
    }

    /// Samples per minibatch for a batch of `batch` samples (the remainder is dropped).
    #[must_use]
    pub fn minibatch_size(&self, batch: usize) -> usize {
        batch / self.minibatches.max(1)
    }

    /// A stable identity of these values: blake3 of the JSON (fields in declaration order), hex.
    #[must_use]
    pub fn hash(&self) -> String {
        let json = serde_json::to_vec(self).expect("PpoConfig serialises");
        blake3::hash(&json).to_hex().to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn documented_defaults() {
        let c = PpoConfig::default();
        assert_eq!((c.gamma, c.gae_lambda, c.clip_range), (0.96, 0.95, 0.2));
        assert_eq!((c.horizon, c.epochs, c.minibatches), (8, 5, 4));
        assert_eq!((c.learning_rate, c.desired_kl, c.lr_factor), (3e-4, Some(0.016), 1.5));
        assert_eq!((c.lr_min, c.lr_max), (1e-5, 1e-2));
        assert_eq!((c.value_coef, c.clip_value_loss, c.entropy_coef, c.max_grad_norm), (1.0, true, 0.0, 1.0));
        assert_eq!((c.init_noise_std, c.clip_observations, c.clip_actions), (0.8, 5.0, 1.0));
        assert_eq!((c.adam_beta1, c.adam_beta2, c.adam_eps), (0.9, 0.999, 1e-8));
        assert_eq!(c.net.actor_hidden, [1024, 1024, 512, 512]);
        assert_eq!(c.net.critic_hidden, [1024, 1024, 512, 512]);
        assert_eq!((c.net.pointnet.as_slice(), c.net.cloud_points), (&[1024, 512, 64][..], 2048));
        assert_eq!(c.net.feature_dim(), 64);
    }

    #[test]
    fn presets_round_trip_and_hash_stably() {
        for name in PRESETS {
            let c = PpoConfig::preset(name).unwrap();
            assert_eq!(c.preset, name);
            let back: PpoConfig = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
            assert_eq!(back, c);
            assert_eq!(back.hash(), c.hash());
        }
        assert_ne!(PpoConfig::cpu().hash(), PpoConfig::paper().hash());
        assert!(matches!(PpoConfig::preset("huge"), Err(PolicyError::UnknownPreset(_))));
        // A partial JSON fills in the defaults; a misspelt field is refused.
        let c: PpoConfig = serde_json::from_str(r#"{"epochs": 3}"#).unwrap();
        assert_eq!((c.epochs, c.gamma), (3, 0.96));
        assert!(serde_json::from_str::<PpoConfig>(r#"{"epoch": 3}"#).is_err());
    }
}
