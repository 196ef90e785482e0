//! [`Preset`]: the model sizes every proposal model comes in, named once.

use std::str::FromStr;

use crate::ProposerError;

/// A model's sizes: `paper` (the reference's), `cpu` (fewer points and narrower encoders, for
/// two cores), `smoke` (tiny, for tests).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    /// The reference's sizes.
    Paper,
    /// Fewer points and narrower encoders.
    Cpu,
    /// Tiny, for tests.
    Smoke,
}

impl FromStr for Preset {
    type Err = ProposerError;

    fn from_str(name: &str) -> Result<Self, ProposerError> {
        match name {
            "paper" => Ok(Self::Paper),
            "cpu" => Ok(Self::Cpu),
            "smoke" => Ok(Self::Smoke),
            _ => Err(ProposerError::InvalidParams {
                what: "preset",
                problem: format!("{name:?} is not paper, cpu or smoke"),
            }),
        }
    }
}
