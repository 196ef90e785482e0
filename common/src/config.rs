//! [`overlay`]: the one rule by which a parameters file changes a preset — PPO's `--ppo`,
//! synthesis's `--params` — so a user learns it once.
//!
//! The file is a JSON object holding any subset of the preset's fields. Objects merge field
//! by field, to any depth (`{"net": {"cloud_points": 512}}` changes that one size and keeps the
//! rest of the preset's network); anything else replaces the preset's value. A field the
//! parameters do not have is refused by name (the structs deny unknown fields), and the
//! preset's own name cannot be overridden: it says where the values started.

use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

/// Why a parameters file could not be laid over a preset.
#[derive(Debug, thiserror::Error)]
pub enum OverlayError {
    /// The file is not a JSON object.
    #[error("{found} is not a JSON object of parameters")]
    NotAnObject {
        /// What it is instead, abridged.
        found: String,
    },
    /// The file names the preset, which is chosen by name instead.
    #[error("\"preset\" is chosen by name (--preset), not overridden")]
    Preset,
    /// The merged values do not make valid parameters (an unknown field, a wrong type).
    #[error("{0}")]
    Invalid(#[from] serde_json::Error),
}

/// `base` with `overrides` laid over it by the rule above.
///
/// ```
/// use serde_json::json;
/// use unidex_common::config::overlay;
/// use unidex_common::policy::PpoConfig;
///
/// let cpu = PpoConfig::preset("cpu")?;
/// let tuned: PpoConfig = overlay(&cpu, &json!({"gamma": 0.99, "net": {"cloud_points": 512}}))?;
/// assert_eq!((tuned.gamma, tuned.net.cloud_points), (0.99, 512));
/// assert_eq!(tuned.net.pointnet, cpu.net.pointnet, "the rest of the network block is the preset's");
/// assert!(overlay(&cpu, &json!({"gamma_typo": 0.99})).is_err());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn overlay<T: Serialize + DeserializeOwned>(base: &T, overrides: &Value) -> Result<T, OverlayError> {
    let Some(fields) = overrides.as_object() else {
        let mut found = overrides.to_string();
        found.truncate(60);
        return Err(OverlayError::NotAnObject { found });
    };
    if fields.contains_key("preset") {
        return Err(OverlayError::Preset);
    }
    let mut merged = serde_json::to_value(base)?;
    merge(&mut merged, overrides);
    Ok(serde_json::from_value(merged)?)
}

/// Puts `over` into `base`: objects field by field, anything else replaced.
fn merge(base: &mut Value, over: &Value) {
    match (base, over) {
        (Value::Object(base), Value::Object(over)) => {
            for (key, value) in over {
                match base.get_mut(key) {
                    Some(slot) => merge(slot, value),
                    None => {
                        base.insert(key.clone(), value.clone());
                    }
                }
            }
        }
        (base, over) => *base = over.clone(),
    }
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;
    use serde_json::json;

    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        a: f32,
        b: Vec<u32>,
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Outer {
        preset: String,
        x: f32,
        inner: Inner,
    }

    fn base() -> Outer {
        Outer { preset: "p".into(), x: 1.0, inner: Inner { a: 2.0, b: vec![1, 2] } }
    }

    #[test]
    fn objects_merge_field_by_field_and_the_rest_replaces() {
        let got = overlay(&base(), &json!({"inner": {"b": [7]}})).unwrap();
        assert_eq!(got, Outer { inner: Inner { a: 2.0, b: vec![7] }, ..base() });
        assert_eq!(overlay(&base(), &json!({})).unwrap(), base());
    }

    #[test]
    fn bad_overrides_are_refused_by_name() {
        let e = overlay(&base(), &json!({"inner": {"c": 1}})).unwrap_err();
        assert!(e.to_string().contains("`c`"), "{e}");
        assert!(matches!(overlay(&base(), &json!({"preset": "q"})), Err(OverlayError::Preset)));
        assert!(matches!(overlay(&base(), &json!([1, 2])), Err(OverlayError::NotAnObject { .. })));
        assert!(matches!(overlay(&base(), &json!({"x": "fast"})), Err(OverlayError::Invalid(_))));
    }
}
