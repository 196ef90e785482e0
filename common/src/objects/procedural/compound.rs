//! Categories made of several overlapping closed parts (a union of watertight solids, see
//! [`Mesh`]): a mug with a handle and a hammer.

use nalgebra::{Point3, Vector3};
use rand::Rng;

use super::revolved::SEGMENTS;
use super::surface::{extrude, revolve, tube};
use crate::objects::mesh::Mesh;

/// A mug: a thick-walled cup (a solid of revolution with a cavity) and a strap handle (a tube
/// along a half circle) whose ends are buried in the wall.
pub(super) fn mug(rng: &mut impl Rng) -> Mesh {
    let r = 1.0;
    let height = rng.random_range(1.2..2.4);
    let wall = rng.random_range(0.1..0.16);
    let floor = rng.random_range(0.1..0.2);
    let inner = r - wall;
    let mut mesh = revolve(
        &[[0.0, 0.0], [r, 0.0], [r, height], [inner, height], [inner, floor], [0.0, floor]],
        SEGMENTS,
    );

    // The handle's ends sit in the middle of the wall; its section is `thick` across the arc
    // and `width` across the mug, narrow enough for the flat end caps to stay inside the wall.
    let span = rng.random_range(0.4..0.7) * height / 2.0;
    let thick = rng.random_range(0.08..0.14);
    let width = rng.random_range(0.12..0.25);
    let (cx, cz) = (r - wall / 2.0, height / 2.0);
    let path: Vec<_> = (0..=16)
        .map(|i| {
            let a = -std::f32::consts::FRAC_PI_2 + std::f32::consts::PI * i as f32 / 16.0;
            Point3::new(cx + span * a.cos(), 0.0, cz + span * a.sin())
        })
        .collect();
    mesh.append(&tube(&path, false, Vector3::y(), [thick, width], 16));
    mesh
}

/// A hammer: a round handle with a head across its top end, the head a block (claw hammer)
/// or a cylinder (mallet).
pub(super) fn hammer(rng: &mut impl Rng) -> Mesh {
    let length = rng.random_range(2.0..4.0);
    let grip = rng.random_range(0.1..0.2);
    let head_len = rng.random_range(0.8..1.6);
    let head_r = rng.random_range(grip * 1.5..grip * 3.0);
    // The handle ends inside the head, a third of the head's height below its top.
    let top = length + head_r / 3.0;
    let mut mesh = revolve(&[[0.0, 0.0], [grip, 0.0], [grip, length], [0.0, length]], SEGMENTS);
    let head = if rng.random_bool(0.5) {
        // A block: a rectangle in xz extruded along y, centred on the handle's axis.
        let (hx, hz) = (head_len / 2.0, head_r);
        let block = extrude(&[[-hx, -hz], [hx, -hz], [hx, hz], [-hx, hz]], [0.0, 0.0], 2.0 * head_r * 0.8);
        // (x, y, z) -> (x, z, -y) is a proper rotation taking the prism's z to -y.
        block.map_points(|p| Point3::new(p.x, p.z - head_r * 0.8, top - head_r - p.y))
    } else {
        // A cylinder along z, turned onto the x axis by the rotation (x, y, z) -> (z, y, -x).
        let drum = revolve(&[[0.0, 0.0], [head_r, 0.0], [head_r, head_len], [0.0, head_len]], SEGMENTS);
        drum.map_points(|p| Point3::new(p.z - head_len / 2.0, p.y, top - head_r - p.x))
    };
    mesh.append(&head);
    mesh
}
