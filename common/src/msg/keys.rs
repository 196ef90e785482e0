//! [`Keys`]: the key expressions of one run. Every role builds its keys here and nowhere else.

use super::MsgError;

/// The key space of one run, all under `unidex/<run>/`:
///
/// | key | what | who publishes |
/// |---|---|---|
/// | `weights` | [`WeightsMsg`](super::WeightsMsg), after every update | learner |
/// | `rollouts/<actor>` | [`RolloutChunk`](super::RolloutChunk)s | each actor |
/// | `metrics` | [`Metrics`](super::Metrics) JSON | learner |
/// | `goals` | [`GoalQuery`](super::GoalQuery) → [`GoalReply`](super::GoalReply) (a queryable) | proposer |
/// | `actors/<actor>` | liveliness token while an actor is up | each actor |
/// | `learner` | liveliness token while the learner is up | learner |
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Keys {
    prefix: String,
}

impl Keys {
    /// The keys of run `run`. Refuses ids that would change the key's structure (`/`, `*`,
    /// `$`, `?`, `#`, spaces) or are empty.
    pub fn new(run: &str) -> Result<Self, MsgError> {
        Ok(Self { prefix: format!("unidex/{}", checked(run)?) })
    }

    /// `unidex/<run>/weights`.
    pub fn weights(&self) -> String {
        format!("{}/weights", self.prefix)
    }

    /// `unidex/<run>/rollouts/<actor>`; `actor` must be a valid id (see [`Keys::new`]).
    pub fn rollouts(&self, actor: &str) -> Result<String, MsgError> {
        Ok(format!("{}/rollouts/{}", self.prefix, checked(actor)?))
    }

    /// `unidex/<run>/rollouts/*`: every actor's chunks.
    pub fn all_rollouts(&self) -> String {
        format!("{}/rollouts/*", self.prefix)
    }

    /// `unidex/<run>/metrics`.
    pub fn metrics(&self) -> String {
        format!("{}/metrics", self.prefix)
    }

    /// `unidex/<run>/goals`.
    pub fn goals(&self) -> String {
        format!("{}/goals", self.prefix)
    }

    /// `unidex/<run>/actors/<actor>`: the actor's liveliness token.
    pub fn actor_token(&self, actor: &str) -> Result<String, MsgError> {
        Ok(format!("{}/actors/{}", self.prefix, checked(actor)?))
    }

    /// `unidex/<run>/actors/*`: every actor's token.
    pub fn all_actors(&self) -> String {
        format!("{}/actors/*", self.prefix)
    }

    /// `unidex/<run>/learner`: the learner's liveliness token.
    pub fn learner_token(&self) -> String {
        format!("{}/learner", self.prefix)
    }

    /// `unidex/<run>/**`: everything the run publishes (what a recorder subscribes to).
    pub fn everything(&self) -> String {
        format!("{}/**", self.prefix)
    }

    /// The last chunk of `key` (the actor id of a rollout key, the id of a token).
    pub fn last_chunk(key: &str) -> &str {
        key.rsplit('/').next().unwrap_or(key)
    }
}

/// `id` if it can be one chunk of a key expression.
fn checked(id: &str) -> Result<&str, MsgError> {
    let valid =
        !id.is_empty() && id.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if valid { Ok(id) } else { Err(MsgError::RunId(id.to_owned())) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_live_under_the_run() {
        let k = Keys::new("run-1").unwrap();
        assert_eq!(k.weights(), "unidex/run-1/weights");
        assert_eq!(k.rollouts("a0").unwrap(), "unidex/run-1/rollouts/a0");
        assert_eq!(k.all_rollouts(), "unidex/run-1/rollouts/*");
        assert_eq!(k.actor_token("a0").unwrap(), "unidex/run-1/actors/a0");
        assert_eq!(k.metrics(), "unidex/run-1/metrics");
        assert_eq!(Keys::last_chunk(&k.actor_token("a0").unwrap()), "a0");
    }

    #[test]
    fn ids_that_would_change_the_key_are_refused() {
        for bad in ["", "a/b", "a*", "**", "a b", "x$y", "q?"] {
            assert!(matches!(Keys::new(bad), Err(MsgError::RunId(_))), "{bad:?}");
        }
        assert!(Keys::new("r").unwrap().rollouts("a/b").is_err());
    }
}
