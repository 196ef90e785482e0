//! Fixtures shared by the crate's tests.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use unidex_common::hand::HandModel;
use unidex_common::objects::{Category, Mesh, SamplingParams, canonicalize, sample_surface};

use crate::synth::object::SceneObject;
use crate::synth::state::{HandState, Tangent};

/// A closed, outward-facing box mesh with these half extents, centred at the origin.
pub fn cuboid_mesh(half: [f32; 3]) -> Mesh {
    let vertices = (0..8)
        .map(|i| {
            let s = |k: usize| if i >> k & 1 == 1 { half[k] } else { -half[k] };
            Point3::new(s(0), s(1), s(2))
        })
        .collect();
    // Two counter-clockwise triangles per face, seen from outside.
    let faces = vec![
        [0, 2, 1],
        [1, 2, 3], // z−
        [4, 5, 6],
        [5, 7, 6], // z+
        [0, 1, 4],
        [1, 5, 4], // y−
        [2, 6, 3],
        [3, 6, 7], // y+
        [0, 4, 2],
        [2, 4, 6], // x−
        [1, 3, 5],
        [3, 7, 5], // x+
    ];
    Mesh::new(vertices, faces)
}

/// A box object with these half extents at `pose`, with a 2048-point cloud.
pub fn cuboid_object(half: [f32; 3], pose: Isometry3<f64>) -> SceneObject {
    let mesh = cuboid_mesh(half);
    let cloud = sample_surface(&mesh, &SamplingParams::default(), 1).unwrap();
    SceneObject::new(&mesh, &cloud, pose).unwrap()
}

/// The first bundled object of `category` at bounding radius `scale`, resting on the table at
/// the origin in its canonical orientation.
pub fn bundled(category: Category, scale: f32) -> SceneObject {
    let mesh = bundled_mesh(category, scale);
    let lift = -mesh.vertices.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
    placed(&mesh, Point3::new(0.0, 0.0, f64::from(lift)))
}

/// The first bundled object of `category` at bounding radius `scale`, its canonical frame's
/// origin at `at`.
pub fn bundled_at(category: Category, scale: f32, at: Point3<f64>) -> SceneObject {
    placed(&bundled_mesh(category, scale), at)
}

fn bundled_mesh(category: Category, scale: f32) -> Mesh {
    canonicalize(&category.generate(0, 0).unwrap()).unwrap().scaled(scale)
}

/// `mesh` with a 2048-point cloud, its frame's origin at `at`.
fn placed(mesh: &Mesh, at: Point3<f64>) -> SceneObject {
    let cloud = sample_surface(mesh, &SamplingParams::default(), 0).unwrap();
    SceneObject::new(mesh, &cloud, Translation3::from(at.coords).into()).unwrap()
}

/// The first bundled box at 8 cm.
pub fn bundled_box() -> SceneObject {
    bundled(Category::Box, 0.08)
}

/// The first procedural ball with this radius.
pub fn bundled_ball(radius: f32) -> SceneObject {
    bundled(Category::Sphere, radius)
}

/// A random root pose and joints uniform in their limits.
pub fn random_state(model: &HandModel, rng: &mut impl Rng) -> HandState {
    HandState {
        translation: Vector3::new(
            rng.random_range(-0.2..0.2),
            rng.random_range(-0.2..0.2),
            rng.random_range(0.0..0.3),
        ),
        rotation: UnitQuaternion::from_euler_angles(
            rng.random_range(-3.0..3.0),
            rng.random_range(-1.5..1.5),
            rng.random_range(-3.0..3.0),
        ),
        joints: model.sample_joints(rng),
    }
}

/// The tangent vector with `value` in component `k` (order of [`Tangent::iter`]).
pub fn tangent_basis(dof: usize, k: usize, value: f64) -> Tangent {
    let mut t = Tangent::zeros(dof);
    if let Some(c) = t.iter_mut().nth(k) {
        *c = value;
    }
    t
}

/// A box with these half extents as a prepared library object: its own single convex piece
/// and a 2048-point cloud (no decomposition, so tests stay quick).
pub fn prepared_box(half: [f32; 3]) -> unidex_common::objects::PreparedObject {
    let mesh = cuboid_mesh(half);
    let cloud = sample_surface(&mesh, &SamplingParams::default(), 1).unwrap();
    unidex_common::objects::PreparedObject { id: "test-box".into(), pieces: vec![mesh.clone()], mesh, cloud }
}
