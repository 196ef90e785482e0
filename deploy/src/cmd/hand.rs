//! `unidex hand`: what the hand model is and where its links go.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde_json::{Value, json};
use unidex_common::hand::{
    Actuation, ActuatorTarget, HandModel, HandPoints, JointKind, Kinematics, ROOT_DOF_NAMES, load_urdf,
    points_in_world,
};

/// `unidex hand ...`
#[derive(Subcommand)]
pub enum HandCommand {
    /// List the joints (name, parent link, axis, limits) and the actuators (6 root + fingers).
    Info {
        #[command(flatten)]
        hand: HandArgs,
        /// Print JSON (`{"joints": [...], "actuators": [...]}`) instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Forward kinematics of one hand state: every link's world pose and the fingertips.
    Fk {
        #[command(flatten)]
        hand: HandArgs,
        /// Joint values in radians, `NAME=VALUE,...`; joints not named are 0.
        #[arg(long, default_value = "")]
        joints: String,
        /// Root pose `x,y,z,qw,qx,qy,qz` (metres; quaternion, normalised); identity if absent.
        #[arg(long, allow_hyphen_values = true)]
        root: Option<String>,
        /// Derive coupled joints (J0 = 1.14·J1) from their leaders instead of taking them
        /// from `--joints`.
        #[arg(long)]
        coupled: bool,
        /// Print JSON (`{"links": {NAME: {"pos", "quat"}}, "tips": {NAME: [x,y,z]}}`).
        #[arg(long)]
        json: bool,
    },
}

/// Which hand to load.
#[derive(Args)]
pub struct HandArgs {
    /// A URDF file instead of the bundled ShadowHand.
    #[arg(long)]
    urdf: Option<PathBuf>,
    /// The hand's points file (fingertips, contact candidates, keypoints); the bundled one
    /// goes with the bundled hand.
    #[arg(long)]
    points: Option<PathBuf>,
}

impl HandArgs {
    fn load(&self) -> anyhow::Result<(HandModel, HandPoints)> {
        let model = match &self.urdf {
            Some(path) => load_urdf(path)?,
            None => HandModel::shadow_hand(),
        };
        let points = match (&self.points, &self.urdf) {
            (Some(path), _) => HandPoints::load(path, &model)?,
            (None, None) => HandPoints::shadow_hand(&model)?,
            (None, Some(_)) => HandPoints::default(),
        };
        Ok((model, points))
    }
}

/// Runs a `unidex hand` subcommand.
pub fn run(cmd: HandCommand) -> anyhow::Result<()> {
    match cmd {
        HandCommand::Info { hand, json } => info(&hand, json),
        HandCommand::Fk { hand, joints, root, coupled, json } => {
            fk(&hand, &joints, root.as_deref(), coupled, json)
        }
    }
}

fn info(hand: &HandArgs, json: bool) -> anyhow::Result<()> {
    let (model, points) = hand.load()?;
    let actuation = Actuation::new(&model);
    let joints: Vec<Value> = model
        .joints
        .iter()
        .map(|j| {
            json!({
                "name": j.name,
                "kind": j.kind,
                "parent": model.parent_name(j.link),
                "child": model.links[j.link].name,
                "axis": j.axis.as_slice(),
                "lower": finite(j.lower),
                "upper": finite(j.upper),
                "effort": finite(j.effort),
                "damping": j.damping,
                "mimic": j.mimic.map(|m| json!({"joint": model.joints[m.leader].name, "multiplier": m.multiplier, "offset": m.offset})),
            })
        })
        .collect();
    let actuators: Vec<Value> = actuation
        .actuators
        .iter()
        .map(|a| {
            let (kind, joint, lower, upper) = match a.target {
                ActuatorTarget::RootTranslation(_) => ("root_translation", None, None, None),
                ActuatorTarget::RootRotation(_) => ("root_rotation", None, None, None),
                ActuatorTarget::Joint(j) => {
                    let joint = &model.joints[j];
                    ("joint", Some(joint.name.as_str()), finite(joint.lower), finite(joint.upper))
                }
            };
            json!({"name": a.name, "kind": kind, "joint": joint, "lower": lower, "upper": upper, "drives_also": a.drives_also})
        })
        .collect();
    if json {
        let out = json!({
            "name": model.name,
            "links": model.links.iter().map(|l| &l.name).collect::<Vec<_>>(),
            "dof": model.dof(),
            "root_dof": ROOT_DOF_NAMES,
            "joints": joints,
            "actuators": actuators,
            "fingertips": points.fingertip_names,
            "contact_candidates": points.contact_candidates.len(),
            "keypoints": points.keypoints.len(),
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "{}: {} links, {} joints, {} actuators ({} root + {} finger)",
        model.name,
        model.links.len(),
        model.dof(),
        actuation.len(),
        ROOT_DOF_NAMES.len(),
        actuation.finger_count()
    );
    println!("\n{:<8} {:<10} {:<14} {:<14} {:>24}  range", "joint", "kind", "parent", "child", "axis");
    for j in &model.joints {
        let axis = j.axis.into_inner();
        let range = match j.kind {
            JointKind::Continuous => "unlimited".to_owned(),
            _ => format!("[{:.3}, {:.3}]", j.lower, j.upper),
        };
        let mimic = j
            .mimic
            .map(|m| format!("  = {}·{}", m.multiplier, model.joints[m.leader].name))
            .unwrap_or_default();
        println!(
            "{:<8} {:<10} {:<14} {:<14} {:>24}  {range}{mimic}",
            j.name,
            format!("{:?}", j.kind).to_lowercase(),
            model.parent_name(j.link).unwrap_or("-"),
            model.links[j.link].name,
            format!("({:.3}, {:.3}, {:.3})", axis.x, axis.y, axis.z),
        );
    }
    println!(
        "\nactuators: {}",
        actuation.actuators.iter().map(|a| a.name.as_str()).collect::<Vec<_>>().join(" ")
    );
    println!(
        "points: {} fingertips, {} contact candidates, {} keypoints",
        points.fingertips.len(),
        points.contact_candidates.len(),
        points.keypoints.len()
    );
    Ok(())
}

fn fk(hand: &HandArgs, joints: &str, root: Option<&str>, coupled: bool, json: bool) -> anyhow::Result<()> {
    let (model, points) = hand.load()?;
    let mut q = vec![0.0f64; model.dof()];
    for item in joints.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (name, value) =
            item.split_once('=').with_context(|| format!("--joints: {item:?} is not NAME=VALUE"))?;
        let value: f64 =
            value.trim().parse().with_context(|| format!("--joints: {name}: {value:?} is not a number"))?;
        if !value.is_finite() {
            bail!("--joints: {name}: value must be finite");
        }
        q[model.joint_index(name.trim())?] = value;
    }
    if coupled {
        let actuation = Actuation::new(&model);
        let finger: Vec<f64> = actuation.finger_joints().iter().map(|&j| q[j]).collect();
        actuation.expand(&finger, &mut q)?;
    }
    let root = match root {
        None => Isometry3::identity(),
        Some(text) => parse_root(text)?,
    };
    let kin = Kinematics::<f64>::new(&model);
    let mut poses = vec![Isometry3::identity(); kin.link_count()];
    kin.forward(&root, &q, &mut poses)?;
    let mut tips = Vec::new();
    points_in_world(&poses, &points.fingertips, &mut tips);
    let links: BTreeMap<&str, Value> = model
        .links
        .iter()
        .zip(&poses)
        .map(|(l, p)| {
            let r = p.rotation.quaternion();
            (l.name.as_str(), json!({"pos": p.translation.vector.as_slice(), "quat": [r.w, r.i, r.j, r.k]}))
        })
        .collect();
    let tips: BTreeMap<&str, Value> = points
        .fingertip_names
        .iter()
        .zip(&tips)
        .map(|(n, p)| (n.as_str(), json!(p.coords.as_slice())))
        .collect();
    if json {
        println!("{}", serde_json::to_string_pretty(&json!({"links": links, "tips": tips}))?);
        return Ok(());
    }
    println!("{:<14} {:>30} {:>40}", "link", "position (m)", "rotation (w, x, y, z)");
    for (l, p) in model.links.iter().zip(&poses) {
        let t = p.translation.vector;
        let r = p.rotation.quaternion();
        println!(
            "{:<14} {:>30} {:>40}",
            l.name,
            format!("({:.4}, {:.4}, {:.4})", t.x, t.y, t.z),
            format!("({:.4}, {:.4}, {:.4}, {:.4})", r.w, r.i, r.j, r.k)
        );
    }
    for (name, p) in &tips {
        println!("tip {name:<10} {p}");
    }
    Ok(())
}

fn parse_root(text: &str) -> anyhow::Result<Isometry3<f64>> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>().with_context(|| format!("--root: {s:?} is not a number")))
        .collect::<Result<_, _>>()?;
    let [x, y, z, w, i, j, k] = v[..] else {
        bail!("--root takes 7 numbers x,y,z,qw,qx,qy,qz; got {}", v.len());
    };
    let q = Quaternion::new(w, i, j, k);
    if !v.iter().all(|c| c.is_finite()) || q.norm() < 1e-9 {
        bail!("--root: the position must be finite and the quaternion non-zero");
    }
    Ok(Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_quaternion(q)))
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}
