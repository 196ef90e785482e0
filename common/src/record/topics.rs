//! [`Topic`]: the one list of a recording's channels.

use super::foxglove;
use super::{EpisodeEnd, EpisodeStart, StepRecord};
use crate::msg::Metrics;

/// A channel of a recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// [`EpisodeStart`](super::EpisodeStart): where an episode begins (seed, object, state).
    EpisodeStart,
    /// [`StepRecord`](super::StepRecord): one control step (action, reward terms, state).
    Step,
    /// [`EpisodeEnd`](super::EpisodeEnd): an episode's return, terms and success.
    EpisodeEnd,
    /// `foxglove.SceneUpdate`: the table, the object and the hand's collision shapes, each in
    /// its own frame, sent at every episode start.
    Scene,
    /// `foxglove.FrameTransforms`: every frame's pose, at every step.
    Transforms,
    /// A run's rollout chunks, as published (safetensors, `unidex.rollout`).
    Rollouts,
    /// A run's weights, as published (safetensors, `unidex.weights`), each version once.
    Weights,
    /// A run's metrics, as published (JSON, `unidex.metrics`).
    Metrics,
}

impl Topic {
    /// Every topic, in channel-id order.
    pub const ALL: [Topic; 8] = [
        Topic::EpisodeStart,
        Topic::Step,
        Topic::EpisodeEnd,
        Topic::Scene,
        Topic::Transforms,
        Topic::Rollouts,
        Topic::Weights,
        Topic::Metrics,
    ];

    /// The channel's topic name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Topic::EpisodeStart => "/unidex/episode/start",
            Topic::Step => "/unidex/step",
            Topic::EpisodeEnd => "/unidex/episode/end",
            Topic::Scene => "/scene",
            Topic::Transforms => "/tf",
            Topic::Rollouts => "/unidex/rollouts",
            Topic::Weights => "/unidex/weights",
            Topic::Metrics => "/unidex/metrics",
        }
    }

    /// The topic called `name`.
    #[must_use]
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The message encoding (MCAP's `message_encoding`).
    #[must_use]
    pub fn encoding(self) -> &'static str {
        match self {
            Topic::Rollouts | Topic::Weights => "safetensors",
            _ => "json",
        }
    }

    /// The schema's name and its JSON Schema (JSON channels): unidex's generated from the
    /// message types, Foxglove's as its documentation gives them. The binary channels have
    /// none: each message names its schema in its own safetensors metadata.
    #[must_use]
    pub fn schema(self) -> Option<(&'static str, String)> {
        let of = |s: schemars::Schema| s.as_value().to_string();
        Some(match self {
            Topic::EpisodeStart => ("unidex.EpisodeStart", of(schemars::schema_for!(EpisodeStart))),
            Topic::Step => ("unidex.Step", of(schemars::schema_for!(StepRecord))),
            Topic::EpisodeEnd => ("unidex.EpisodeEnd", of(schemars::schema_for!(EpisodeEnd))),
            Topic::Metrics => ("unidex.metrics", of(schemars::schema_for!(Metrics))),
            Topic::Scene => ("foxglove.SceneUpdate", foxglove::SCENE_UPDATE_SCHEMA.to_owned()),
            Topic::Transforms => ("foxglove.FrameTransforms", foxglove::FRAME_TRANSFORMS_SCHEMA.to_owned()),
            Topic::Rollouts | Topic::Weights => return None,
        })
    }
}
