//! Solids of revolution: each category is a profile handed to [`revolve`].

use rand::Rng;

use super::surface::revolve;
use crate::objects::mesh::Mesh;

/// Points around the axis of every solid of revolution.
pub(super) const SEGMENTS: u32 = 48;

/// `count + 1` profile points on the circle of radius `r` centred at `[0, z0]`, from angle
/// `from` to `to` (radians, 0 pointing outward along the radius), both ends included.
fn arc(r: f32, z0: f32, from: f32, to: f32, count: u32) -> impl Iterator<Item = [f32; 2]> {
    (0..=count).map(move |i| {
        let a = from + (to - from) * i as f32 / count as f32;
        [r * a.cos(), z0 + r * a.sin()]
    })
}

/// A cylinder from a flat disc to a long rod (height 0.3 to 4 radii).
pub(super) fn cylinder(rng: &mut impl Rng) -> Mesh {
    let h = rng.random_range(0.3..4.0);
    revolve(&[[0.0, 0.0], [1.0, 0.0], [1.0, h], [0.0, h]], SEGMENTS)
}

/// A cone, sharp or truncated (top radius up to half the base), squat to tall.
pub(super) fn cone(rng: &mut impl Rng) -> Mesh {
    let h = rng.random_range(0.5..3.0);
    let top = rng.random_range(0.0f32..0.5);
    if top < 0.05 {
        revolve(&[[0.0, 0.0], [1.0, 0.0], [0.0, h]], SEGMENTS)
    } else {
        revolve(&[[0.0, 0.0], [1.0, 0.0], [top, h], [0.0, h]], SEGMENTS)
    }
}

/// A capsule: a cylinder (length 0.2 to 4 radii) with hemispherical ends.
pub(super) fn capsule(rng: &mut impl Rng) -> Mesh {
    use std::f32::consts::FRAC_PI_2;
    let h = rng.random_range(0.2..4.0);
    // The arcs' end points on the axis are the poles.
    let profile: Vec<_> = arc(1.0, 0.0, -FRAC_PI_2, 0.0, 8).chain(arc(1.0, h, 0.0, FRAC_PI_2, 8)).collect();
    revolve(&profile, SEGMENTS)
}

/// A bottle: a body with a rounded base, a smooth shoulder, a neck and a lip.
pub(super) fn bottle(rng: &mut impl Rng) -> Mesh {
    let body = rng.random_range(1.5..3.5);
    let shoulder = rng.random_range(0.4..1.2);
    let neck_r = rng.random_range(0.25..0.5);
    let neck = rng.random_range(0.3..1.0);
    let base = 0.1;
    let mut profile = vec![[0.0, 0.0], [1.0 - base, 0.0], [1.0, base], [1.0, body]];
    // Cosine blend from the body radius to the neck radius.
    profile.extend((1..=8).map(|i| {
        let s = i as f32 / 8.0;
        let r = neck_r + (1.0 - neck_r) * (1.0 + (std::f32::consts::PI * s).cos()) / 2.0;
        [r, body + shoulder * s]
    }));
    let top = body + shoulder + neck;
    let lip = neck_r * 1.15;
    profile.extend([[neck_r, top - 0.12], [lip, top - 0.1], [lip, top], [0.0, top]]);
    revolve(&profile, SEGMENTS)
}

/// A bowl: a foot ring, a curved wall of some thickness, a hollow inside open at the top.
pub(super) fn bowl(rng: &mut impl Rng) -> Mesh {
    use std::f32::consts::FRAC_PI_2;
    let rim = 1.0;
    let height = rng.random_range(0.35..0.9);
    let foot = rng.random_range(0.3..0.6);
    let foot_h = rng.random_range(0.03..0.1);
    let wall = rng.random_range(0.04..0.1);
    const STEPS: u32 = 12;
    let mut profile = vec![[0.0, 0.0], [foot, 0.0]];
    // Outer wall: from the foot up to the rim, a quarter of an ellipse.
    profile.extend((0..=STEPS).map(|i| {
        let a = FRAC_PI_2 * i as f32 / STEPS as f32;
        [foot + (rim - foot) * a.sin(), foot_h + (height - foot_h) * (1.0 - a.cos())]
    }));
    // Inner wall: over the rim and down to the centre of the floor, `wall` inside the outer one.
    let inner = rim - wall;
    let floor = foot_h + wall;
    profile.extend((0..STEPS).map(|i| {
        let a = FRAC_PI_2 * (STEPS - i) as f32 / STEPS as f32;
        [inner * a.sin(), floor + (height - floor) * (1.0 - a.cos())]
    }));
    profile.push([0.0, floor]);
    revolve(&profile, SEGMENTS)
}
