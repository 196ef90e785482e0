//! The procedural object library: parametric, seeded categories standing in for the paper's
//! ShapeNet meshes, which cannot be shipped.
//!
//! Instance `k` of a category under a library seed is a pure function of the three, so a
//! manifest only needs to name them. Families, one file each: `polyhedral` (hulls and
//! prisms), `revolved` (solids of revolution), `parametric` (spheres, superquadrics and tori) and
//! `compound` (unions of parts), all built from the builders in `surface`.

mod compound;
mod parametric;
mod polyhedral;
mod revolved;
mod surface;

use std::fmt;
use std::str::FromStr;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::check::check;
use super::error::{ObjectError, Result};
use super::mesh::Mesh;

/// One procedural object category. Every instance is watertight and outward-facing; the mug
/// and the hammer are unions of overlapping closed parts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Category {
    /// Cuboids, from boards to near-cubes.
    Box,
    /// Cuboids with rounded edges and corners.
    RoundedBox,
    /// Hulls of random points on an ellipsoid.
    ConvexPolytope,
    /// Discs to rods.
    Cylinder,
    /// Sharp and truncated cones.
    Cone,
    /// Cylinders with hemispherical ends.
    Capsule,
    /// Triaxial ellipsoids, near-spheres included.
    Ellipsoid,
    /// Superquadrics: boxy, diamond-like or star-like.
    Superellipsoid,
    /// Rings and doughnuts.
    Torus,
    /// Bottles with shoulder, neck and lip.
    Bottle,
    /// Hollow bowls on a foot ring.
    Bowl,
    /// Hollow cups with a strap handle (a union of two parts).
    Mug,
    /// L-shaped brackets.
    LShape,
    /// T-shaped bars.
    TShape,
    /// Plus-shaped plates.
    Cross,
    /// A handle with a block or drum head (a union of two parts).
    Hammer,
    /// Balls: spheres from coarsely faceted to smooth, with small seeded dents.
    Sphere,
}

impl Category {
    /// Every category, in a fixed order (the order of the bundled set and of `objects list`).
    /// New categories go at the end, so the objects already in a set keep their places.
    pub const ALL: [Category; 17] = [
        Self::Box,
        Self::RoundedBox,
        Self::ConvexPolytope,
        Self::Cylinder,
        Self::Cone,
        Self::Capsule,
        Self::Ellipsoid,
        Self::Superellipsoid,
        Self::Torus,
        Self::Bottle,
        Self::Bowl,
        Self::Mug,
        Self::LShape,
        Self::TShape,
        Self::Cross,
        Self::Hammer,
        Self::Sphere,
    ];

    /// The snake_case name used in manifests, ids and on the command line.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Box => "box",
            Self::RoundedBox => "rounded_box",
            Self::ConvexPolytope => "convex_polytope",
            Self::Cylinder => "cylinder",
            Self::Cone => "cone",
            Self::Capsule => "capsule",
            Self::Ellipsoid => "ellipsoid",
            Self::Superellipsoid => "superellipsoid",
            Self::Torus => "torus",
            Self::Bottle => "bottle",
            Self::Bowl => "bowl",
            Self::Mug => "mug",
            Self::LShape => "l_shape",
            Self::TShape => "t_shape",
            Self::Cross => "cross",
            Self::Hammer => "hammer",
            Self::Sphere => "sphere",
        }
    }

    /// Instance `instance` of this category under library seed `seed`: deterministic, checked
    /// (never degenerate), in the category's own units (canonicalise before use).
    pub fn generate(self, instance: u32, seed: u64) -> Result<Mesh> {
        let id = procedural_id(self, instance);
        // Each (seed, category, instance) gets its own stream, so instances do not shift when
        // a category's generator draws more or fewer numbers.
        let mut key = blake3::Hasher::new();
        key.update(b"unidex procedural v1");
        key.update(&seed.to_le_bytes());
        key.update(self.name().as_bytes());
        key.update(&instance.to_le_bytes());
        let rng = &mut ChaCha8Rng::from_seed(*key.finalize().as_bytes());
        let mesh = match self {
            Self::Box => polyhedral::cuboid(rng),
            Self::RoundedBox => polyhedral::rounded_box(rng),
            Self::ConvexPolytope => polyhedral::convex_polytope(rng),
            Self::Cylinder => Ok(revolved::cylinder(rng)),
            Self::Cone => Ok(revolved::cone(rng)),
            Self::Capsule => Ok(revolved::capsule(rng)),
            Self::Ellipsoid => Ok(parametric::ellipsoid(rng)),
            Self::Superellipsoid => Ok(parametric::superellipsoid(rng)),
            Self::Torus => Ok(parametric::torus(rng)),
            Self::Bottle => Ok(revolved::bottle(rng)),
            Self::Bowl => Ok(revolved::bowl(rng)),
            Self::Mug => Ok(compound::mug(rng)),
            Self::LShape => polyhedral::l_shape(rng),
            Self::TShape => polyhedral::t_shape(rng),
            Self::Cross => polyhedral::cross(rng),
            Self::Hammer => Ok(compound::hammer(rng)),
            Self::Sphere => Ok(parametric::sphere(rng)),
        }
        .map_err(|e| e.with_object(&id))?;
        check(&mesh).map_err(|d| ObjectError::Degenerate(d).with_object(&id))?;
        Ok(mesh)
    }
}

/// The id of a procedural instance, shared by all its scales: `mug-007`.
#[must_use]
pub fn procedural_id(category: Category, instance: u32) -> String {
    format!("{}-{instance:03}", category.name())
}

impl fmt::Display for Category {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Category {
    type Err = ObjectError;

    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| ObjectError::UnknownCategory(s.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_through_parse_and_serde() {
        for c in Category::ALL {
            assert_eq!(c.name().parse::<Category>().unwrap(), c);
            assert_eq!(serde_json::to_string(&c).unwrap(), format!("\"{}\"", c.name()));
        }
        assert!("teapot".parse::<Category>().is_err());
    }
}
