//! The proposal models trained from a dataset directory as `unidex synth` writes one: the
//! held-out split, checkpoints, resume, and refusals of what is not a model's checkpoint.

use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unidex_common::objects::bundled_set;
use unidex_proposer::glow::{GlowParams, GraspGlow};
use unidex_proposer::ipdf::{GraspIpdf, IpdfParams};
use unidex_proposer::synth::dataset::{DatasetManifest, FORMAT, GraspRecord, ManifestObject, ObjectGrasps};
use unidex_proposer::training::run::{optimizer_file, weights_file};
use unidex_proposer::training::{SceneParams, TrainParams, Trainable, TrainingSet, load, train};

/// A dataset of `n` grasps of one bundled box, rotations scattered about one, two in three
/// valid, written by the dataset writer.
fn dataset(dir: &Path, n: usize) {
    let id = "box-000-s0.06";
    assert!(bundled_set().get(id).is_ok());
    let rng = &mut ChaCha8Rng::seed_from_u64(1);
    let grasps = (0..n)
        .map(|i| {
            let r = UnitQuaternion::from_scaled_axis(
                Vector3::new(1.2, 0.0, 0.0) + Vector3::from_fn(|_, _| rng.random_range(-0.2..0.2)),
            );
            GraspRecord {
                translation: [0.3, 0.1, 0.15],
                rotation: [r.w, r.i, r.j, r.k],
                // The joints move together (one closing amount) plus a little noise: structure a
                // flow can learn beyond ActNorm's per-number start.
                joints: {
                    let close: f32 = rng.random_range(-0.2..0.2);
                    (0..22).map(|j| 0.04 * j as f32 + close + rng.random_range(-0.005..0.005)).collect()
                },
                object_pose: [0.3, 0.1, 0.06, 1.0, 0.0, 0.0, 0.0],
                valid: i % 3 != 0,
                held: true,
                touching: [true; 6],
                q1: 0.1,
                penetration: 0.0,
                table_penetration: 0.0,
                displacement: [0.0; 6],
                energy: [0.0; 7],
            }
        })
        .collect::<Vec<_>>();
    let file = ObjectGrasps {
        object_id: id.into(),
        category: "box".into(),
        scale: 0.06,
        seed: 0,
        joint_names: (0..22).map(|j| format!("J{j}")).collect(),
        config: "{}".into(),
        grasps,
    };
    file.write(&dir.join(ObjectGrasps::file_name(id))).unwrap();
    DatasetManifest {
        format: FORMAT.into(),
        config: serde_json::json!({}),
        objects: vec![ManifestObject {
            id: id.into(),
            category: "box".into(),
            scale: 0.06,
            seed: 0,
            file: ObjectGrasps::file_name(id),
            grasps: n,
            valid: file.valid_count(),
            held: n,
        }],
    }
    .write(dir)
    .unwrap();
}

fn params(steps: usize) -> TrainParams {
    TrainParams { steps, checkpoint_every: 3, batch: 4, held_out_share: 0.25, ..TrainParams::ipdf() }
}

#[test]
fn a_run_holds_out_grasps_checkpoints_and_resumes_to_the_same_weights() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data, 48);
    let scene = SceneParams { table_share: 0.25, ..SceneParams::default() };
    let model = IpdfParams { scene: scene.clone(), ..IpdfParams::smoke() };
    let set =
        TrainingSet::load(std::slice::from_ref(&data), &bundled_set(), &scene, model.encoder.points, 0.25)
            .unwrap();
    assert_eq!(set.train.len() + set.held_out.len(), 32, "only the valid grasps");
    assert!(!set.held_out.is_empty() && set.held_out.len() < 16, "{} held out", set.held_out.len());
    let scene_points = &set.scenes[0].points;
    assert_eq!(scene_points.len(), model.encoder.points);
    assert!(scene_points.iter().all(|p| p.z >= -1e-4), "the scene stands on the table");

    let whole = tmp.path().join("whole");
    let report = train::<GraspIpdf>(&set, &model, &params(6), &whole, &()).unwrap();
    assert_eq!((report.steps, report.resumed_from), (6, 0));
    let curve: Vec<usize> = report.held_out_curve.iter().map(|&(step, _)| step).collect();
    assert_eq!(curve, [3, 6], "the held-out figure at each checkpoint");
    assert_eq!(report.held_out_curve[1].1, report.held_out_log_likelihood.unwrap());
    assert!(report.held_out_log_likelihood.unwrap().is_finite() && report.final_loss.unwrap() > 0.0);

    let parts = tmp.path().join("parts");
    assert_eq!(train::<GraspIpdf>(&set, &model, &params(3), &parts, &()).unwrap().steps, 3);
    let resumed = train::<GraspIpdf>(&set, &model, &params(6), &parts, &()).unwrap();
    assert_eq!((resumed.steps, resumed.resumed_from), (6, 3));
    let a: GraspIpdf = load(&weights_file::<GraspIpdf>(&whole)).unwrap();
    let b: GraspIpdf = load(&weights_file::<GraspIpdf>(&parts)).unwrap();
    assert_eq!(a.store().values(), b.store().values(), "a resumed run trains on the same batches");

    // A run stopped between the optimiser's write and the weights' leaves the optimiser a
    // checkpoint ahead: the weights are resumed, with fresh moments.
    let torn = tmp.path().join("torn");
    train::<GraspIpdf>(&set, &model, &params(3), &torn, &()).unwrap();
    std::fs::copy(optimizer_file::<GraspIpdf>(&whole), optimizer_file::<GraspIpdf>(&torn)).unwrap();
    let resumed = train::<GraspIpdf>(&set, &model, &params(6), &torn, &()).unwrap();
    assert_eq!((resumed.steps, resumed.resumed_from), (6, 3));

    // Another shape in the same directory is refused, and the checkpoint is left as it was.
    let before = std::fs::read(weights_file::<GraspIpdf>(&whole)).unwrap();
    let other = IpdfParams { head: vec![32], ..model.clone() };
    let err = train::<GraspIpdf>(&set, &other, &params(9), &whole, &()).unwrap_err().to_string();
    assert!(err.contains("another model"), "{err}");
    assert_eq!(std::fs::read(weights_file::<GraspIpdf>(&whole)).unwrap(), before);

    // A file that is not GraspIPDF weights is named and refused.
    let foreign = tmp.path().join("foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    let file = weights_file::<GraspIpdf>(&foreign);
    std::fs::copy(data.join("box-000-s0.06.safetensors"), &file).unwrap();
    let err = load::<GraspIpdf>(&file).unwrap_err().to_string();
    assert!(err.contains("ipdf.safetensors") && err.contains("format"), "{err}");
    // GraspGlow weights are not GraspIPDF's either.
    let glow = train::<GraspGlow>(&glow_set(&data), &GlowParams::smoke(), &params(3), &foreign, &()).unwrap();
    assert!(glow.held_out_log_likelihood.unwrap().is_finite());
    std::fs::copy(weights_file::<GraspGlow>(&foreign), &file).unwrap();
    let err = load::<GraspIpdf>(&file).unwrap_err().to_string();
    assert!(err.contains("unidex-glow/1"), "{err}");
}

fn glow_set(data: &Path) -> TrainingSet {
    let shape = GlowParams::smoke();
    TrainingSet::load(&[data.to_path_buf()], &bundled_set(), &shape.scene, shape.points, 0.25).unwrap()
}

/// GraspGlow through the shared loop: ActNorm starts from the first batch, and the held-out
/// grasps' likelihood rises as it trains on their neighbours.
#[test]
fn glow_trains_through_the_loop_and_its_held_out_likelihood_rises() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data, 300);
    let set = glow_set(&data);
    let shape = GlowParams::smoke();
    let run = |steps: usize, dir: &str| {
        let params = TrainParams { batch: 32, ..params(steps) };
        train::<GraspGlow>(&set, &shape, &params, &tmp.path().join(dir), &())
            .unwrap()
            .held_out_log_likelihood
            .unwrap()
    };
    let (early, later) = (run(1, "a"), run(80, "b"));
    assert!(later > early + 5.0, "held-out log-likelihood {early} after one step, {later} after 80");
    let glow: GraspGlow = load(&weights_file::<GraspGlow>(&tmp.path().join("b"))).unwrap();
    assert_eq!(glow.shape(), &shape);
}

#[test]
fn a_dataset_naming_an_unknown_object_is_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    dataset(tmp.path(), 6);
    let path = tmp.path().join("box-000-s0.06.safetensors");
    let mut file = ObjectGrasps::read(&path).unwrap();
    file.object_id = "no-such-object".into();
    file.write(&path).unwrap();
    let model = IpdfParams::smoke();
    let err = TrainingSet::load(
        &[tmp.path().to_path_buf()],
        &bundled_set(),
        &model.scene,
        model.encoder.points,
        0.1,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("no-such-object") && err.contains("box-000-s0.06.safetensors"), "{err}");
}
