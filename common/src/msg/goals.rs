//! The proposer's queryable on `goals`: a [`GoalQuery`] (an object's surface cloud and how
//! many grasps) in, a [`GoalReply`] (that many grasps with their log-probabilities) out. Both
//! are plain safetensors, so a Python client needs nothing but `safetensors` and zenoh.

use super::MsgError;
use super::envelope::{Array, Envelope};

const QUERY: &str = "unidex.goal_query";
const REPLY: &str = "unidex.goals";

/// The most points and grasps one query may ask for: enough for any scene cloud, few enough
/// that a query cannot make the proposer allocate without bound.
pub const MAX_QUERY_POINTS: usize = 1 << 20;
/// See [`MAX_QUERY_POINTS`].
pub const MAX_QUERY_GRASPS: usize = 1024;
/// The farthest a query's point may lie from the table frame's origin (m): a tabletop scene,
/// not coordinates whose squares overflow.
pub const MAX_QUERY_EXTENT: f32 = 100.0;

/// A request for grasps: tensor `points` (N × 3 f32, the object's surface in the table frame:
/// z up, table at z = 0) and metadata `k`. `schema`/`schema_version` may be left out; a query
/// without them is read as the current version.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalQuery {
    /// The object's surface points.
    pub points: Vec<[f32; 3]>,
    /// Grasps wanted.
    pub k: usize,
}

impl GoalQuery {
    /// The query's bytes.
    pub fn encode(&self) -> Result<Vec<u8>, MsgError> {
        let data = self.points.iter().flatten().copied().collect();
        Envelope::new(QUERY)
            .field("k", self.k)
            .array("points", Array::F32 { shape: vec![self.points.len(), 3], data })
            .encode()
    }

    /// Reads a query; refuses another schema or version, a missing or misshapen `points`,
    /// non-finite points, and `k` or the point count outside their bounds.
    pub fn decode(bytes: &[u8]) -> Result<Self, MsgError> {
        let m = Envelope::open_unlabelled(bytes, QUERY)?;
        let k: usize = m.field("k")?;
        let shape = m.shape("points")?;
        let n = match shape.as_slice() {
            [n, 3] => *n,
            _ => {
                return Err(MsgError::Shape {
                    schema: QUERY,
                    tensor: "points".into(),
                    found: format!("{shape:?}"),
                    expected: "[N, 3]".into(),
                });
            }
        };
        if !(1..=MAX_QUERY_GRASPS).contains(&k) || !(1..=MAX_QUERY_POINTS).contains(&n) {
            return Err(MsgError::Field {
                schema: QUERY,
                field: format!(
                    "k = {k} and {n} points (k in 1..={MAX_QUERY_GRASPS}, points in 1..={MAX_QUERY_POINTS})"
                ),
            });
        }
        let flat = m.f32s("points", &[n, 3])?;
        if let Some(i) = flat.iter().position(|v| v.abs() > MAX_QUERY_EXTENT) {
            return Err(MsgError::Field {
                schema: QUERY,
                field: format!("points: point {} lies beyond {MAX_QUERY_EXTENT} m", i / 3),
            });
        }
        Ok(Self { points: flat.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect(), k })
    }
}

/// K grasps: tensors `translation` (K × 3) and `rotation` (K × 4, w x y z) of the hand root in
/// the query's table frame, `joints` (K × J, rad) and `log_prob` (K, `log p(R, t, θ | X)`).
#[derive(Clone, Debug, PartialEq)]
pub struct GoalReply {
    /// The hand root's positions (m).
    pub translation: Vec<[f32; 3]>,
    /// The hand root's orientations, quaternions w x y z.
    pub rotation: Vec<[f32; 4]>,
    /// Each grasp's joints.
    pub joints: Vec<Vec<f32>>,
    /// Each grasp's log-probability under the models.
    pub log_prob: Vec<f32>,
}

impl GoalReply {
    /// The reply's bytes; refuses grasps whose fields disagree in count or joint width.
    pub fn encode(&self) -> Result<Vec<u8>, MsgError> {
        let k = self.translation.len();
        let width = self.joints.first().map_or(0, Vec::len);
        if self.rotation.len() != k
            || self.joints.len() != k
            || self.log_prob.len() != k
            || self.joints.iter().any(|j| j.len() != width)
        {
            return Err(MsgError::Field {
                schema: REPLY,
                field: "grasps of unequal counts or joint widths".into(),
            });
        }
        let f32s = |shape: Vec<usize>, data: Vec<f32>| Array::F32 { shape, data };
        Envelope::new(REPLY)
            .array("translation", f32s(vec![k, 3], self.translation.iter().flatten().copied().collect()))
            .array("rotation", f32s(vec![k, 4], self.rotation.iter().flatten().copied().collect()))
            .array("joints", f32s(vec![k, width], self.joints.iter().flatten().copied().collect()))
            .array("log_prob", f32s(vec![k], self.log_prob.clone()))
            .encode()
    }

    /// Reads a reply; refuses another schema or version, misshapen or non-finite tensors.
    pub fn decode(bytes: &[u8]) -> Result<Self, MsgError> {
        let m = Envelope::open(bytes, REPLY)?;
        let k = m.shape("log_prob")?.first().copied().unwrap_or(0);
        let width = m.shape("joints")?.get(1).copied().unwrap_or(0);
        let translation = m.f32s("translation", &[k, 3])?;
        let rotation = m.f32s("rotation", &[k, 4])?;
        let joints = m.f32s("joints", &[k, width])?;
        Ok(Self {
            translation: translation.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
            rotation: rotation.chunks_exact(4).map(|q| [q[0], q[1], q[2], q[3]]).collect(),
            joints: if width == 0 {
                vec![Vec::new(); k]
            } else {
                joints.chunks_exact(width).map(<[f32]>::to_vec).collect()
            },
            log_prob: m.f32s("log_prob", &[k])?,
        })
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use safetensors::tensor::{Dtype, TensorView};

    use super::*;

    #[test]
    fn queries_and_replies_round_trip() {
        let q = GoalQuery { points: vec![[0.0, 0.1, 0.2], [0.3, 0.4, 0.5]], k: 8 };
        assert_eq!(GoalQuery::decode(&q.encode().unwrap()).unwrap(), q);
        let r = GoalReply {
            translation: vec![[0.1, 0.0, 0.2]],
            rotation: vec![[1.0, 0.0, 0.0, 0.0]],
            joints: vec![vec![0.5; 22]],
            log_prob: vec![-3.5],
        };
        assert_eq!(GoalReply::decode(&r.encode().unwrap()).unwrap(), r);
    }

    /// What a Python client writes: `safetensors.numpy.save({"points": p}, {"k": "64"})`.
    #[test]
    fn a_plain_safetensors_query_without_schema_is_read_and_a_bad_one_is_named() {
        let plain = |points: &[f32], shape: Vec<usize>, k: &str| {
            let bytes: Vec<u8> = points.iter().flat_map(|v| v.to_le_bytes()).collect();
            let view = TensorView::new(Dtype::F32, shape, &bytes).unwrap();
            safetensors::serialize([("points", view)], Some(HashMap::from([("k".to_owned(), k.to_owned())])))
                .unwrap()
        };
        let q = GoalQuery::decode(&plain(&[0.0, 0.0, 0.1], vec![1, 3], "64")).unwrap();
        assert_eq!((q.k, q.points.len()), (64, 1));
        let err = GoalQuery::decode(&plain(&[0.0, 0.0], vec![1, 2], "64")).unwrap_err().to_string();
        assert!(err.contains("points") && err.contains("[N, 3]"), "{err}");
        let err = GoalQuery::decode(&plain(&[0.0, 0.0, 0.1], vec![1, 3], "0")).unwrap_err().to_string();
        assert!(err.contains("k = 0"), "{err}");
        let err = GoalQuery::decode(&plain(&[1e20, 0.0, 0.1], vec![1, 3], "4")).unwrap_err().to_string();
        assert!(err.contains("beyond"), "{err}");
        let err = GoalQuery::decode(&plain(&[f32::NAN, 0.0, 0.1], vec![1, 3], "4")).unwrap_err().to_string();
        assert!(err.contains("points"), "{err}");
        let foreign = Envelope::new("unidex.weights").field("k", 4).encode().unwrap();
        assert!(GoalQuery::decode(&foreign).unwrap_err().to_string().contains("unidex.weights"));
        assert!(GoalQuery::decode(b"not a message").is_err());
    }
}
