//! The visual channels, in Foxglove's schemas (JSON encoding): a [`SceneUpdate`] of the table,
//! the object and the hand's collision shapes, each attached to its own frame, and per step
//! the [`FrameTransforms`] that move those frames. Environment `i` of a recording sits in frame
//! `env<i>`, laid out on a grid so parallel environments appear side by side.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::hand::{HandModel, Primitive};
use crate::objects::Mesh;

/// `foxglove.SceneUpdate`'s JSON Schema.
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("../../assets/foxglove/SceneUpdate.json");
/// `foxglove.FrameTransforms`' JSON Schema.
pub const FRAME_TRANSFORMS_SCHEMA: &str = include_str!("../../assets/foxglove/FrameTransforms.json");

/// Distance between neighbouring environments on the display grid (m).
pub const ENV_SPACING: f64 = 0.6;

/// A timestamp.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: u32,
    /// Nanoseconds.
    pub nsec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the epoch.
    #[must_use]
    pub fn from_nanos(ns: u64) -> Self {
        Self { sec: (ns / 1_000_000_000) as u32, nsec: (ns % 1_000_000_000) as u32 }
    }
}

/// A duration; zero means forever.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Duration {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nsec: u32,
}

/// A vector (also Foxglove's `Point3`, which has the same fields).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3f {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// A rotation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// A pose.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Vector3f,
    /// Orientation.
    pub orientation: Quaternion,
}

/// A colour, components in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

/// A box (`size`: full extents) or an ellipsoid (`size`: diameters).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SizedPrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Extents.
    pub size: Vector3f,
    /// Colour.
    pub color: Color,
}

/// A cylinder along its pose's z axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CylinderPrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Diameters (x, y) and length (z).
    pub size: Vector3f,
    /// Scale of the bottom face (1: a cylinder).
    pub bottom_scale: f64,
    /// Scale of the top face.
    pub top_scale: f64,
    /// Colour.
    pub color: Color,
}

/// A triangle mesh.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TriangleListPrimitive {
    /// Pose of the mesh's frame.
    pub pose: Pose,
    /// Vertices.
    pub points: Vec<Vector3f>,
    /// Colour of every vertex (when `colors` is empty).
    pub color: Color,
    /// Per-vertex colours (unused: empty).
    pub colors: Vec<Color>,
    /// Three vertex indices per triangle.
    pub indices: Vec<u32>,
}

/// A key–value pair of an entity's metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// One drawn thing, made of primitives in one frame. The kinds unidex does not draw (arrows,
/// lines, texts, models) are written as the empty arrays Foxglove expects.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneEntity {
    /// Time of the entity.
    pub timestamp: Time,
    /// The frame it is drawn in.
    pub frame_id: String,
    /// Identifier; a later entity with the same id replaces it.
    pub id: String,
    /// Zero: until replaced.
    pub lifetime: Duration,
    /// Follow `frame_id` as it moves.
    pub frame_locked: bool,
    /// Metadata.
    pub metadata: Vec<KeyValuePair>,
    /// Always empty.
    pub arrows: Vec<serde_json::Value>,
    /// Boxes.
    pub cubes: Vec<SizedPrimitive>,
    /// Spheres.
    pub spheres: Vec<SizedPrimitive>,
    /// Cylinders.
    pub cylinders: Vec<CylinderPrimitive>,
    /// Always empty.
    pub lines: Vec<serde_json::Value>,
    /// Meshes.
    pub triangles: Vec<TriangleListPrimitive>,
    /// Always empty.
    pub texts: Vec<serde_json::Value>,
    /// Always empty.
    pub models: Vec<serde_json::Value>,
}

/// Removal of entities (unused by unidex: entities are replaced by id).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneEntityDeletion {
    /// Entities older than this are removed.
    pub timestamp: Time,
    /// 0: the one with `id`; 1: all.
    #[serde(rename = "type")]
    pub kind: u8,
    /// The id for kind 0.
    pub id: String,
}

/// `foxglove.SceneUpdate`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneUpdate {
    /// Removals.
    pub deletions: Vec<SceneEntityDeletion>,
    /// Entities added or replaced.
    pub entities: Vec<SceneEntity>,
}

/// One frame's pose in its parent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    /// Time.
    pub timestamp: Time,
    /// Parent frame.
    pub parent_frame_id: String,
    /// This frame.
    pub child_frame_id: String,
    /// Translation in the parent.
    pub translation: Vector3f,
    /// Rotation in the parent.
    pub rotation: Quaternion,
}

/// `foxglove.FrameTransforms`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameTransforms {
    /// The transforms.
    pub transforms: Vec<FrameTransform>,
}

const HAND: Color = Color { r: 0.85, g: 0.72, b: 0.58, a: 1.0 };
const OBJECT: Color = Color { r: 0.2, g: 0.45, b: 0.85, a: 1.0 };
const TABLE: Color = Color { r: 0.55, g: 0.55, b: 0.55, a: 1.0 };

/// The frame of environment `env`.
#[must_use]
pub fn env_frame(env: u32) -> String {
    format!("env{env}")
}

/// The frame of `child` (a link name or `object`) inside environment `env`.
#[must_use]
pub fn frame_in_env(env: u32, child: &str) -> String {
    format!("env{env}/{child}")
}

/// Where environment `env` of `envs` sits on the display grid (world frame).
#[must_use]
pub fn env_offset(env: u32, envs: u32) -> Vector3<f64> {
    let cols = f64::from(envs.max(1)).sqrt().ceil() as u32;
    Vector3::new(f64::from(env % cols) * ENV_SPACING, f64::from(env / cols) * ENV_SPACING, 0.0)
}

fn vector(v: &Vector3<f64>) -> Vector3f {
    Vector3f { x: v.x, y: v.y, z: v.z }
}

fn pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    Pose {
        position: vector(&iso.translation.vector),
        orientation: Quaternion { x: q.i, y: q.j, z: q.k, w: q.w },
    }
}

fn entity(time: Time, frame_id: String, id: String) -> SceneEntity {
    SceneEntity {
        timestamp: time,
        frame_id,
        id,
        lifetime: Duration::default(),
        frame_locked: true,
        metadata: Vec::new(),
        arrows: Vec::new(),
        cubes: Vec::new(),
        spheres: Vec::new(),
        cylinders: Vec::new(),
        lines: Vec::new(),
        triangles: Vec::new(),
        texts: Vec::new(),
        models: Vec::new(),
    }
}

fn triangles(mesh_vertices: &[Point3<f32>], faces: &[[u32; 3]], color: Color) -> TriangleListPrimitive {
    TriangleListPrimitive {
        pose: pose(&Isometry3::identity()),
        points: mesh_vertices.iter().map(|p| vector(&p.coords.cast())).collect(),
        color,
        colors: Vec::new(),
        indices: faces.iter().flatten().copied().collect(),
    }
}

/// One entity per hand link, in the link's frame (`env<i>/<link>`): capsules as a cylinder
/// and two spheres, boxes, spheres, cylinders, and convex hulls as triangles.
#[must_use]
pub fn hand_entities(model: &HandModel, env: u32, time: Time) -> Vec<SceneEntity> {
    model
        .links
        .iter()
        .filter(|link| !link.collision.is_empty())
        .map(|link| {
            let frame = frame_in_env(env, &link.name);
            let mut e = entity(time, frame.clone(), frame);
            for shape in &link.collision {
                let color = HAND;
                match shape {
                    Primitive::Sphere { center, radius } => {
                        let d = 2.0 * radius;
                        e.spheres.push(SizedPrimitive {
                            pose: pose(&Isometry3::translation(center.x, center.y, center.z)),
                            size: Vector3f { x: d, y: d, z: d },
                            color,
                        });
                    }
                    Primitive::Capsule { a, b, radius } => {
                        let axis = b - a;
                        let rotation =
                            UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
                                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                            });
                        let mid = nalgebra::center(a, b);
                        let d = 2.0 * radius;
                        e.cylinders.push(CylinderPrimitive {
                            pose: pose(&Isometry3::from_parts(mid.coords.into(), rotation)),
                            size: Vector3f { x: d, y: d, z: axis.norm() },
                            bottom_scale: 1.0,
                            top_scale: 1.0,
                            color,
                        });
                        for end in [a, b] {
                            e.spheres.push(SizedPrimitive {
                                pose: pose(&Isometry3::translation(end.x, end.y, end.z)),
                                size: Vector3f { x: d, y: d, z: d },
                                color,
                            });
                        }
                    }
                    Primitive::Cuboid { pose: p, half_extents } => {
                        e.cubes.push(SizedPrimitive {
                            pose: pose(p),
                            size: vector(&(2.0 * half_extents)),
                            color,
                        });
                    }
                    Primitive::Cylinder { pose: p, radius, half_length } => {
                        let d = 2.0 * radius;
                        e.cylinders.push(CylinderPrimitive {
                            pose: pose(p),
                            size: Vector3f { x: d, y: d, z: 2.0 * half_length },
                            bottom_scale: 1.0,
                            top_scale: 1.0,
                            color,
                        });
                    }
                    Primitive::ConvexHull { points } => {
                        let points: Vec<Point3<f32>> = points.iter().map(|p| p.cast()).collect();
                        if let Ok(hull) = Mesh::hull_of(&points) {
                            e.triangles.push(triangles(&hull.vertices, &hull.faces, color));
                        }
                    }
                }
            }
            e
        })
        .collect()
}

/// The object's mesh in its frame (`env<i>/object`), with its id as metadata.
#[must_use]
pub fn object_entity(mesh: &Mesh, object_id: &str, env: u32, time: Time) -> SceneEntity {
    let frame = frame_in_env(env, "object");
    let mut e = entity(time, frame.clone(), frame);
    e.triangles.push(triangles(&mesh.vertices, &mesh.faces, OBJECT));
    e.metadata.push(KeyValuePair { key: "object".into(), value: object_id.into() });
    e
}

/// The table: a 0.5 m square slab whose top is the environment frame's z = 0.
#[must_use]
pub fn table_entity(env: u32, time: Time) -> SceneEntity {
    let frame = env_frame(env);
    let mut e = entity(time, frame.clone(), format!("{frame}/table"));
    e.cubes.push(SizedPrimitive {
        pose: pose(&Isometry3::translation(0.0, 0.0, -0.01)),
        size: Vector3f { x: 0.5, y: 0.5, z: 0.02 },
        color: TABLE,
    });
    e
}

/// A transform from a nalgebra pose (f32, as the simulator gives them).
#[must_use]
pub fn transform(
    time: Time,
    parent: String,
    child: String,
    pose_in_parent: &Isometry3<f32>,
) -> FrameTransform {
    let p = pose(&pose_in_parent.cast());
    FrameTransform {
        timestamp: time,
        parent_frame_id: parent,
        child_frame_id: child,
        translation: p.position,
        rotation: p.orientation,
    }
}
