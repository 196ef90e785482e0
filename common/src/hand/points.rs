//! Named points fixed to the hand's links: fingertips, the contact candidates that grasp
//! synthesis draws from, and the keypoints of the self-penetration energy.
//!
//! They are data kept beside the URDF (`common/assets/shadow_hand.points.json`) so a user's
//! hand brings its own.

use std::path::Path;

use nalgebra::Point3;
use serde::Deserialize;

use super::HandError;
use super::model::HandModel;

/// A point fixed in a link's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkPoint {
    /// Index of the link (into [`HandModel::links`]).
    pub link: usize,
    /// Position in the link frame (m).
    pub pos: Point3<f64>,
}

/// The hand's point sets.
#[derive(Clone, Debug, Default)]
pub struct HandPoints {
    /// Fingertip names (`ff`, `mf`, `rf`, `lf`, `th` for the ShadowHand), in order.
    pub fingertip_names: Vec<String>,
    /// Fingertip points, one per name.
    pub fingertips: Vec<LinkPoint>,
    /// Candidate contact points on the palmar side of the palm and finger capsules.
    pub contact_candidates: Vec<LinkPoint>,
    /// Points on the capsule axes for the self-penetration energy.
    pub keypoints: Vec<LinkPoint>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PointsFile {
    /// Free text for people; ignored.
    #[serde(default, rename = "about")]
    _about: Option<serde::de::IgnoredAny>,
    fingertips: Vec<NamedEntry>,
    contact_candidates: Vec<Entry>,
    keypoints: Vec<Entry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NamedEntry {
    name: String,
    link: String,
    pos: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    link: String,
    pos: [f64; 3],
}

/// The bundled ShadowHand points file.
pub const SHADOW_HAND_POINTS: &str = include_str!("../../assets/shadow_hand.points.json");

impl HandPoints {
    /// The bundled ShadowHand's points, checked against `model`.
    pub fn shadow_hand(model: &HandModel) -> Result<Self, HandError> {
        Self::parse(SHADOW_HAND_POINTS, "<bundled shadow_hand.points.json>".as_ref(), model)
    }

    /// Loads a points file for `model`.
    pub fn load(path: &Path, model: &HandModel) -> Result<Self, HandError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| HandError::Points { path: path.to_owned(), problem: e.to_string() })?;
        Self::parse(&text, path, model)
    }

    /// Parses points JSON; every link must exist in `model` and every coordinate be finite.
    pub fn parse(text: &str, path: &Path, model: &HandModel) -> Result<Self, HandError> {
        let problem = |problem: String| HandError::Points { path: path.to_owned(), problem };
        let file: PointsFile = serde_json::from_str(text).map_err(|e| problem(e.to_string()))?;
        let resolve = |section: &str, link: &str, pos: [f64; 3]| -> Result<LinkPoint, HandError> {
            let link = model.link_index(link).map_err(|e| problem(format!("{section}: {e}")))?;
            if !pos.iter().all(|v| v.is_finite()) {
                return Err(problem(format!("{section}: position {pos:?} is not finite")));
            }
            Ok(LinkPoint { link, pos: Point3::from(pos) })
        };
        let fingertips = file
            .fingertips
            .iter()
            .map(|e| resolve("fingertips", &e.link, e.pos))
            .collect::<Result<_, _>>()?;
        let list = |section: &str, entries: &[Entry]| {
            entries.iter().map(|e| resolve(section, &e.link, e.pos)).collect::<Result<Vec<_>, _>>()
        };
        Ok(Self {
            fingertip_names: file.fingertips.iter().map(|e| e.name.clone()).collect(),
            fingertips,
            contact_candidates: list("contact_candidates", &file.contact_candidates)?,
            keypoints: list("keypoints", &file.keypoints)?,
        })
    }
}
