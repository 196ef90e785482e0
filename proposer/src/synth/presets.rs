//! The named sets of synthesis parameters.
//!
//! | preset | what it is |
//! |---|---|
//! | `paper` | §A and SPEC.md as written: DexGraspNet's 4 contacts, eq. 1 with its weights and no E_hpen. [`SynthParams::default`] |
//! | `enveloping` | 8 contacts, E_hpen at 100, the table at 300: the grasps that hold (`BENCHMARKS.md`, "Grasp synthesis") |
//!
//! Why `enveloping` differs, each change measured side by side on the bundled boxes,
//! cylinders and balls:
//! - **E_hpen 100.** Without it a finger pushed through an object stays there (see
//!   `energy/hand_penetration.rs`).
//! - **8 contacts.** Four contacts pull four points of the hand onto the surface; the rest of
//!   the hand floats. The validation's press then holds a 12 cm ball (0.45 kg) with two or
//!   three links, and their motors' compliance lets it sag out: a quarter of the ball grasps
//!   hold. With eight, more fingers lie on the object and most hold.
//! - **w_tpen 300.** Each contact's E_dis pulls at 100 per metre; at eq. 1's 40 the table
//!   cannot hold eight of them back, and a third of the box and cylinder grasps ended with a
//!   finger under the table.

use serde_json::Value;
use unidex_common::config::overlay;

use crate::error::ProposerError;
use crate::synth::synthesizer::SynthParams;

/// The names [`SynthParams::preset`] accepts.
pub const PRESETS: [&str; 2] = ["paper", "enveloping"];

impl SynthParams {
    /// §A as written (the default).
    #[must_use]
    pub fn paper() -> Self {
        Self::default()
    }

    /// Grasps that envelop the object: see the module documentation.
    #[must_use]
    pub fn enveloping() -> Self {
        let mut p = Self { preset: "enveloping".into(), ..Self::default() };
        p.anneal.contacts = 8;
        p.weights.hpen = 100.0;
        p.weights.tpen = 300.0;
        p
    }

    /// The preset called `name` (one of [`PRESETS`]).
    pub fn preset(name: &str) -> Result<Self, ProposerError> {
        match name {
            "paper" => Ok(Self::paper()),
            "enveloping" => Ok(Self::enveloping()),
            _ => Err(ProposerError::InvalidParams {
                what: "preset",
                problem: format!("{name:?} is none of {}", PRESETS.join(", ")),
            }),
        }
    }

    /// These parameters with the fields of `overrides` (a JSON object, nested like
    /// `SynthParams`, e.g. `{"weights": {"tpen": 40}}`) laid over them by
    /// [`unidex_common::config::overlay`]'s rule, the one `--ppo` follows too.
    pub fn with_overrides(&self, overrides: &Value) -> Result<Self, ProposerError> {
        overlay(self, overrides).map_err(|e| ProposerError::InvalidParams {
            what: "synthesis parameters",
            problem: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    #[test]
    fn presets_are_named_and_differ_where_documented() {
        for name in PRESETS {
            assert_eq!(SynthParams::preset(name).unwrap().preset, name);
        }
        let (paper, enveloping) = (SynthParams::paper(), SynthParams::enveloping());
        assert_eq!((paper.anneal.contacts, paper.weights.hpen, paper.weights.tpen), (4, 0.0, 40.0));
        assert_eq!(
            (enveloping.anneal.contacts, enveloping.weights.hpen, enveloping.weights.tpen),
            (8, 100.0, 300.0)
        );
        let mut back = enveloping.clone();
        back.preset = "paper".into();
        back.anneal.contacts = 4;
        back.weights.hpen = 0.0;
        back.weights.tpen = 40.0;
        assert_eq!(back, paper, "nothing else differs");
        let err = SynthParams::preset("huge").unwrap_err().to_string();
        assert!(err.contains("huge") && err.contains("enveloping"), "{err}");
    }

    #[test]
    fn overrides_go_field_by_field_and_unknown_fields_are_refused() {
        let p = SynthParams::enveloping().with_overrides(&json!({"weights": {"tpen": 40}})).unwrap();
        assert_eq!((p.weights.tpen, p.weights.hpen, p.anneal.contacts), (40.0, 100.0, 8));
        assert_eq!(p.preset, "enveloping");
        let err = SynthParams::paper().with_overrides(&json!({"wieghts": {"pen": 1}})).unwrap_err();
        assert!(err.to_string().contains("wieghts"), "{err}");
        let err = SynthParams::paper().with_overrides(&json!({"anneal": {"stpes": 1}})).unwrap_err();
        assert!(err.to_string().contains("stpes"), "{err}");
        assert!(SynthParams::paper().with_overrides(&json!([1])).is_err());
        let err = SynthParams::paper().with_overrides(&json!({"preset": "enveloping"})).unwrap_err();
        assert!(err.to_string().contains("preset"), "{err}");
    }
}
