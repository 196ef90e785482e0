//! A training set: the valid grasps of synthesis datasets ([`crate::synth::dataset`]) and the
//! scene each was made in, as every proposal model reads them.
//!
//! A scene is the object's surface cloud in its settled pose plus points of the table around
//! it, in the table frame (z up, table at z = 0) moved so the object's centre is over the
//! origin; the grasps are moved with it. The held-out part is chosen by a hash of the object
//! id and the grasp's index, so it stays the same grasps as a dataset grows.

use std::f32::consts::TAU;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Rotation3, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};
use unidex_common::objects::{Manifest, SamplingParams, bounding_sphere, farthest_point_sampling};

use crate::ProposerError;
use crate::synth::dataset::{DatasetManifest, ObjectGrasps};

/// How a scene cloud is made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SceneParams {
    /// The share of the encoder's points on the table; the object gets the rest. Default 1/8
    /// (128 of 1024).
    pub table_share: f32,
    /// Radius of the table disc around the object's centre, in units of the object's scale
    /// (bounding-sphere radius). Default 1.5.
    pub table_reach: f32,
}

impl Default for SceneParams {
    fn default() -> Self {
        Self { table_share: 0.125, table_reach: 1.5 }
    }
}

impl SceneParams {
    /// Table points in a cloud of `points`.
    #[must_use]
    pub fn table_points(&self, points: usize) -> usize {
        ((self.table_share * points as f32).round() as usize).min(points.saturating_sub(1))
    }
}

impl Scene {
    /// The scene of an object whose surface, in the table frame, is `surface`: its bounding
    /// sphere's centre (at z = 0) becomes the origin, the surface is thinned by farthest point
    /// sampling (or repeated) to its share of `points`, and a disc of table points reaching
    /// `table_reach` sphere radii fills the rest. Training sets and served queries are made
    /// alike by this one function.
    pub fn from_surface(
        object_id: &str,
        surface: &[Point3<f32>],
        points: usize,
        params: &SceneParams,
    ) -> Result<Self, ProposerError> {
        if surface.is_empty() {
            return Err(ProposerError::EmptyCloud);
        }
        let valid = (0.0..1.0).contains(&params.table_share)
            && params.table_reach.is_finite()
            && params.table_reach >= 0.0;
        if !valid {
            return Err(ProposerError::InvalidParams {
                what: "scene",
                problem: format!(
                    "table_share {} must be in [0, 1) and table_reach {} finite and ≥ 0",
                    params.table_share, params.table_reach
                ),
            });
        }
        let sphere = bounding_sphere(surface);
        if !sphere.radius.is_finite() || !sphere.center.coords.iter().all(|c| c.is_finite()) {
            return Err(ProposerError::NonFiniteOutput {
                what: "the surface's bounding sphere",
                problem: format!("centre {:?}, radius {}", sphere.center, sphere.radius),
            });
        }
        let centre = Vector3::new(sphere.center.x, sphere.center.y, 0.0);
        let table_points = params.table_points(points);
        let object_points = points - table_points;
        let kept: Vec<usize> = if surface.len() >= object_points {
            farthest_point_sampling(surface, object_points)
        } else {
            (0..object_points).map(|i| i % surface.len()).collect()
        };
        let mut cloud: Vec<Point3<f32>> = kept.iter().map(|&i| surface[i] - centre).collect();
        cloud.extend(table_disc(table_points, params.table_reach * sphere.radius));
        Ok(Self { object_id: object_id.to_owned(), points: cloud, centre })
    }
}

/// One object in its settled pose, as the encoder sees it.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The object's manifest id.
    pub object_id: String,
    /// The cloud: object points then table points, the object centred over the origin.
    pub points: Vec<Point3<f32>>,
    /// Where the origin of the scene is in the table frame (the object's centre, at z = 0).
    pub centre: Vector3<f32>,
}

/// One valid grasp, in its scene's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Example {
    /// Index of its scene in [`TrainingSet::scenes`].
    pub scene: usize,
    /// The hand root's rotation.
    pub rotation: Rotation3<f32>,
    /// The hand root's position.
    pub translation: Vector3<f32>,
    /// The joints (rad), in [`TrainingSet::joint_names`] order.
    pub joints: Vec<f32>,
}

/// Examples as the models take them: each scene's cloud and its grasp, turned together.
#[derive(Clone, Debug, Default)]
pub struct Batch {
    /// Each example's scene cloud.
    pub clouds: Vec<Vec<Point3<f32>>>,
    /// The hand root's rotations.
    pub rotations: Vec<Rotation3<f32>>,
    /// The hand root's positions (the object's centre over the origin).
    pub translations: Vec<Vector3<f32>>,
    /// The joints.
    pub joints: Vec<Vec<f32>>,
}

/// The scenes and grasps to train on and to hold out.
#[derive(Clone, Debug)]
pub struct TrainingSet {
    /// Every scene, one per object file.
    pub scenes: Vec<Scene>,
    /// The grasps trained on.
    pub train: Vec<Example>,
    /// The grasps held out for validation.
    pub held_out: Vec<Example>,
    /// The hand's joint names.
    pub joint_names: Vec<String>,
}

impl TrainingSet {
    /// The valid grasps of the dataset directories `dirs`, their objects looked up in
    /// `objects`, each scene a cloud of `points`; `held_out_share` of the grasps held out. A
    /// file that is not a dataset file, an object the manifest lacks, or hands with different
    /// joints are errors naming them.
    pub fn load(
        dirs: &[PathBuf],
        objects: &Manifest,
        scene: &SceneParams,
        points: usize,
        held_out_share: f32,
    ) -> Result<Self, ProposerError> {
        let mut set =
            Self { scenes: Vec::new(), train: Vec::new(), held_out: Vec::new(), joint_names: Vec::new() };
        for dir in dirs {
            let manifest = DatasetManifest::read(dir)?;
            for object in &manifest.objects {
                let path = dir.join(&object.file);
                let grasps = ObjectGrasps::read(&path)?;
                set.add(&grasps, objects, scene, points, held_out_share).map_err(|e| e.with_path(&path))?;
            }
        }
        if set.train.is_empty() {
            return Err(ProposerError::BadDataset {
                problem: format!("no valid grasps to train on in {}", display(dirs)),
            });
        }
        Ok(set)
    }

    fn add(
        &mut self,
        grasps: &ObjectGrasps,
        objects: &Manifest,
        params: &SceneParams,
        points: usize,
        held_out_share: f32,
    ) -> Result<(), ProposerError> {
        let valid: Vec<(usize, _)> = grasps.grasps.iter().enumerate().filter(|(_, g)| g.valid).collect();
        let Some((_, first)) = valid.first() else { return Ok(()) };
        if self.joint_names.is_empty() {
            self.joint_names.clone_from(&grasps.joint_names);
        } else if self.joint_names != grasps.joint_names {
            return Err(ProposerError::BadDataset {
                problem: format!(
                    "its hand's joints {:?} differ from {:?}",
                    grasps.joint_names, self.joint_names
                ),
            });
        }
        // Synthesis settles each object once; every grasp of a file shares the pose.
        let pose = first.object::<f32>();
        let entry = objects
            .get(&grasps.object_id)
            .map_err(|e| ProposerError::from(e).with_object(&grasps.object_id))?;
        let table_points = params.table_points(points);
        let object_points = points - table_points;
        let cloud =
            entry.point_cloud(&SamplingParams { points: object_points, ..SamplingParams::default() })?;
        if cloud.points.len() != object_points {
            return Err(ProposerError::BadDataset {
                problem: format!(
                    "object {} yields {} surface points, not {object_points}",
                    grasps.object_id,
                    cloud.points.len()
                ),
            });
        }
        let surface: Vec<Point3<f32>> = cloud.points.iter().map(|p| pose * p).collect();
        let made = Scene::from_surface(&grasps.object_id, &surface, points, params)?;
        let centre = made.centre;
        let scene = self.scenes.len();
        self.scenes.push(made);
        for (i, g) in valid {
            let root = g.root::<f32>();
            let example = Example {
                scene,
                rotation: root.rotation.to_rotation_matrix(),
                translation: root.translation.vector - centre,
                joints: g.joints.clone(),
            };
            if held_out(&grasps.object_id, i, held_out_share) {
                self.held_out.push(example);
            } else {
                self.train.push(example);
            }
        }
        Ok(())
    }

    /// `examples` with each scene turned by its yaw about the vertical through the origin,
    /// and the grasps turned with them.
    #[must_use]
    pub fn batch(&self, examples: &[&Example], yaws: &[f32]) -> Batch {
        let mut batch = Batch::default();
        for (e, &yaw) in examples.iter().zip(yaws) {
            let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
            batch.clouds.push(self.scenes[e.scene].points.iter().map(|p| turn * p).collect());
            batch.rotations.push(turn * e.rotation);
            batch.translations.push(turn * e.translation);
            batch.joints.push(e.joints.clone());
        }
        batch
    }
}

/// A random yaw in [0, 2π).
pub fn random_yaw(rng: &mut impl Rng) -> f32 {
    rng.random_range(0.0..TAU)
}

/// `count` points spread evenly over a disc of `radius` on the table (a sunflower spiral).
fn table_disc(count: usize, radius: f32) -> impl Iterator<Item = Point3<f32>> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..count).map(move |i| {
        let r = radius * ((i as f32 + 0.5) / count as f32).sqrt();
        let a = golden * i as f32;
        Point3::new(r * a.cos(), r * a.sin(), 0.0)
    })
}

fn held_out(object_id: &str, index: usize, share: f32) -> bool {
    let hash = blake3::hash(format!("{object_id}#{index}").as_bytes());
    let word = u32::from_le_bytes(hash.as_bytes()[..4].try_into().expect("4 bytes"));
    (f64::from(word) / f64::from(u32::MAX)) < f64::from(share)
}

fn display(dirs: &[PathBuf]) -> String {
    dirs.iter().map(|d| Path::display(d).to_string()).collect::<Vec<_>>().join(", ")
}
