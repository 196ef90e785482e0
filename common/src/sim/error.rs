//! [`SimError`]: what can go wrong building or stepping a tabletop world.

/// An error from the tabletop physics. Each variant names what was wrong, so a caller can log
/// it with the object's id or the episode and carry on.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A [`SimParams`](super::SimParams) field has a value no world can use.
    #[error("sim parameter {name} = {value}: must be {rule}")]
    InvalidParam {
        /// The field.
        name: &'static str,
        /// Its value, as written.
        value: String,
        /// What it must be.
        rule: &'static str,
    },
    /// The hand model cannot be built into a world.
    #[error("hand model cannot be simulated: {reason}")]
    InvalidHand {
        /// What is wrong with it.
        reason: String,
    },
    /// The object has no convex pieces.
    #[error("object has no convex pieces")]
    NoPieces,
    /// A convex piece of the object cannot be a collider (too few, non-finite or coplanar
    /// vertices).
    #[error("object piece {piece} ({vertices} vertices) is degenerate: no convex hull")]
    DegeneratePiece {
        /// Index of the piece.
        piece: usize,
        /// Its vertex count.
        vertices: usize,
    },
    /// The object's pieces enclose no volume, so it would have no mass.
    #[error("object has no mass (volume {volume:e} m³)")]
    Massless {
        /// The pieces' total volume.
        volume: f32,
    },
    /// An argument has the wrong length.
    #[error("shape mismatch: {what}: expected {expected}, got {got}")]
    Shape {
        /// Which argument.
        what: &'static str,
        /// The length the hand needs.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A pose or value given to [`Tabletop::place`](super::Tabletop::place) is NaN or
    /// infinite; the world is left as it was.
    #[error("non-finite {what} given to place")]
    NonFinitePlacement {
        /// Which argument.
        what: &'static str,
    },
    /// The world's state went non-finite during a control step. It was rolled back to the
    /// state before that step, velocities zeroed; the episode should be ended.
    #[error("world state went non-finite during a control step ({bodies} bodies); rolled back")]
    NonFiniteState {
        /// How many rigid bodies were found non-finite.
        bodies: usize,
    },
    /// rapier panicked inside a physics step (seen with the `multibody` joint model: a clamp of
    /// NaN in a joint motor). The world's caches may be half updated, so it refuses every
    /// later step; the episode should be ended and a new world built.
    #[error("the physics engine panicked during a step ({message}); this world steps no more")]
    EnginePanic {
        /// The panic's message, or what is known of it.
        message: String,
    },
}

impl SimError {
    /// Whether the world failed while stepping ([`SimError::NonFiniteState`],
    /// [`SimError::EnginePanic`]): the episode or run ends there, a new world carries on; every
    /// other variant is a caller's mistake.
    #[must_use]
    pub fn is_step_failure(&self) -> bool {
        matches!(self, Self::NonFiniteState { .. } | Self::EnginePanic { .. })
    }
}
