//! Synthesis end to end on small bundled boxes: the files it writes read back with the
//! documented tensors, and an interrupted run resumes without redoing or half-writing.

use std::panic::AssertUnwindSafe;
use std::path::Path;
use std::sync::Mutex;

use safetensors::SafeTensors;
use safetensors::tensor::Dtype;
use unidex_common::objects::{DecompositionCache, ObjectParams, bundled_set};
use unidex_proposer::synth::dataset::{DatasetManifest, MANIFEST, ObjectGrasps, TENSORS};
use unidex_proposer::synth::{
    AnnealParams, SynthHand, SynthObserver, SynthParams, Synthesizer, synthesize_into,
};

/// Grasps per object: enough to see every tensor's shape, few enough to stay quick.
const N: usize = 3;

fn synthesizer() -> Synthesizer {
    let params =
        SynthParams { anneal: AnnealParams { steps: 150, ..Default::default() }, ..Default::default() };
    Synthesizer::new(SynthHand::shadow_hand().unwrap(), params).unwrap()
}

fn temp_files(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect()
}

/// Records what a run did; panics when told to, as a killed run would stop.
#[derive(Default)]
struct Log {
    finished: Mutex<Vec<(String, bool)>>,
    kill_before: Option<usize>,
}

impl SynthObserver for Log {
    fn object_started(&self, _id: &str, index: usize, _of: usize) {
        assert!(self.kill_before != Some(index), "killed before object {index}");
    }

    fn object_finished(&self, id: &str, _grasps: &ObjectGrasps, skipped: bool) {
        self.finished.lock().unwrap().push((id.to_owned(), skipped));
    }
}

#[test]
fn a_synthesised_file_has_the_documented_tensors() {
    let manifest = bundled_set();
    let entry = manifest.get("box-000-s0.08").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cache = DecompositionCache::new(dir.path().join("cache"));
    let out = dir.path().join("grasps");
    let synth = synthesizer();
    let outcomes =
        synthesize_into(&synth, &out, &[entry], N, 5, (&ObjectParams::default(), &cache), &()).unwrap();
    assert_eq!(outcomes.len(), 1);
    assert!(!outcomes[0].skipped);

    let path = out.join("box-000-s0.08.safetensors");
    let bytes = std::fs::read(&path).unwrap();
    let tensors = SafeTensors::deserialize(&bytes).unwrap();
    let dof = synth.hand().model().dof();
    let expected: [(&str, Dtype, Vec<usize>); 12] = [
        ("translation", Dtype::F32, vec![N, 3]),
        ("rotation", Dtype::F32, vec![N, 4]),
        ("joints", Dtype::F32, vec![N, dof]),
        ("object_pose", Dtype::F32, vec![N, 7]),
        ("valid", Dtype::U8, vec![N]),
        ("held", Dtype::U8, vec![N]),
        ("touching", Dtype::U8, vec![N, 6]),
        ("q1", Dtype::F32, vec![N]),
        ("penetration", Dtype::F32, vec![N]),
        ("table_penetration", Dtype::F32, vec![N]),
        ("displacement", Dtype::F32, vec![N, 6]),
        ("energy", Dtype::F32, vec![N, 7]),
    ];
    assert_eq!(expected.each_ref().map(|e| e.0), TENSORS);
    for (name, dtype, shape) in expected {
        let t = tensors.tensor(name).unwrap();
        assert_eq!((t.dtype(), t.shape()), (dtype, shape.as_slice()), "{name}");
    }
    let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
    let meta = header.metadata().as_ref().unwrap();
    assert_eq!(meta["object_id"], "box-000-s0.08");
    assert_eq!(meta["scale"], "0.08");
    assert_eq!(meta["config"], synth.config_json().unwrap());
    let config: SynthParams = serde_json::from_str(&meta["config"]).unwrap();
    assert_eq!(config.anneal, synth.params().anneal);

    let back = ObjectGrasps::read(&path).unwrap();
    assert_eq!(back, outcomes[0].grasps);
    for g in &back.grasps {
        // Unit quaternions, the object resting on the table, the coupling kept.
        let norm = |q: &[f32]| q.iter().map(|v| v * v).sum::<f32>().sqrt();
        assert!((norm(&g.rotation) - 1.0).abs() < 1e-5 && (norm(&g.object_pose[3..]) - 1.0).abs() < 1e-5);
        assert!(g.object_pose[2] > 0.0 && g.penetration >= 0.0 && g.q1 >= 0.0);
        let joints: Vec<f64> = g.joints.iter().map(|&v| f64::from(v)).collect();
        assert!(synth.hand().coupling().violation(&joints).unwrap() < 1e-6);
    }
    let listed = DatasetManifest::read(&out).unwrap();
    assert_eq!(listed.objects.len(), 1);
    assert_eq!((listed.objects[0].grasps, listed.objects[0].valid), (N, back.valid_count()));
    assert_eq!(listed.objects[0].held, back.held_count());
    assert!(temp_files(&out).is_empty());
}

/// A run killed before its second object leaves the first complete and nothing half-written;
/// a half-written file of the second (left by a write killed mid-way) is removed on rerun,
/// the first object is skipped and the second synthesised.
#[test]
fn an_interrupted_run_resumes() {
    let manifest = bundled_set();
    let entries = [manifest.get("box-000-s0.06").unwrap(), manifest.get("box-001-s0.06").unwrap()];
    let dir = tempfile::tempdir().unwrap();
    let cache = DecompositionCache::new(dir.path().join("cache"));
    let objects = (&ObjectParams::default(), &cache);
    let out = dir.path().join("grasps");
    let synth = synthesizer();

    let killed = Log { kill_before: Some(1), ..Log::default() };
    let run = std::panic::catch_unwind(AssertUnwindSafe(|| {
        synthesize_into(&synth, &out, &entries, N, 9, objects, &killed)
    }));
    assert!(run.is_err(), "the run should have been killed");
    assert_eq!(*killed.finished.lock().unwrap(), [("box-000-s0.06".to_owned(), false)]);
    let first = ObjectGrasps::read(&out.join("box-000-s0.06.safetensors")).unwrap();
    assert_eq!(DatasetManifest::read(&out).unwrap().objects.len(), 1);
    assert!(!out.join("box-001-s0.06.safetensors").exists());
    std::fs::write(out.join(".box-001-s0.06.safetensors.k1ll3d.tmp"), b"half a file").unwrap();

    let resumed = Log::default();
    let outcomes = synthesize_into(&synth, &out, &entries, N, 9, objects, &resumed).unwrap();
    assert_eq!(
        *resumed.finished.lock().unwrap(),
        [("box-000-s0.06".to_owned(), true), ("box-001-s0.06".to_owned(), false)]
    );
    assert_eq!(outcomes[0].grasps, first);
    assert!(temp_files(&out).is_empty());
    let listed = DatasetManifest::read(&out).unwrap();
    assert_eq!(
        listed.objects.iter().map(|o| o.id.as_str()).collect::<Vec<_>>(),
        ["box-000-s0.06", "box-001-s0.06"]
    );
    assert!(out.join(MANIFEST).exists());

    // Another configuration into the same directory is refused, naming the file.
    let other = Synthesizer::new(
        SynthHand::shadow_hand().unwrap(),
        SynthParams { anneal: AnnealParams { steps: 151, ..Default::default() }, ..Default::default() },
    )
    .unwrap();
    let err = synthesize_into(&other, &out, &entries, N, 9, objects, &()).unwrap_err().to_string();
    assert!(err.contains("box-000-s0.06.safetensors") && err.contains("other parameters"), "{err}");

    // So is a file another format version wrote, and it is left as it was.
    let old = out.join("box-001-s0.06.safetensors");
    let view = safetensors::tensor::TensorView::new(Dtype::U8, vec![1], &[1]).unwrap();
    let metadata = std::collections::HashMap::from([("format".to_owned(), "unidex-grasps/1".to_owned())]);
    let bytes = safetensors::serialize([("valid", view)], Some(metadata)).unwrap();
    std::fs::write(&old, &bytes).unwrap();
    let err = synthesize_into(&synth, &out, &entries, N, 9, objects, &()).unwrap_err().to_string();
    assert!(err.contains("box-001-s0.06.safetensors") && err.contains("unidex-grasps/1"), "{err}");
    assert_eq!(std::fs::read(&old).unwrap(), bytes, "the other version's file is untouched");
}
