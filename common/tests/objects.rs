//! The object library as its users rely on it: every category, canonicalisation and scales,
//! convex pieces, the decomposition cache, point clouds, splits, manifests and mesh import.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unidex_common::objects::{
    BUNDLED_INSTANCES, CacheStatus, Category, DecompositionCache, DecompositionParams, Manifest,
    ManifestEntry, Mesh, ObjectParams, SCALES, SamplingParams, Solid, Source, Split, SplitParams,
    assign_splits, bundled_set, canonicalize, check, decompose, import_tree, load_mesh, sample_surface,
};

/// Fraction of the mesh's volume that the union of its convex pieces must cover.
const COVERAGE: f64 = 0.99;

fn entry(id: &str) -> ManifestEntry {
    bundled_set().get(id).unwrap().clone()
}

fn max_radius(mesh: &Mesh) -> f32 {
    mesh.vertices.iter().map(|p| p.coords.norm()).fold(0.0, f32::max)
}

/// Outward plane `(n, d)` (points with `n·p > d` are outside) of every face of a hull, except
/// slivers: a face under 1e-5 high (in unit-sphere units) has a normal made of f32 rounding
/// noise, and its neighbours bound the hull within that height anyway.
fn planes(piece: &Mesh) -> Vec<(Vector3<f32>, f32)> {
    (0..piece.faces.len())
        .filter_map(|i| {
            let [a, b, c] = piece.triangle(i);
            let n = piece.face_cross(i);
            let longest = [(b - a).norm(), (c - b).norm(), (a - c).norm()].into_iter().fold(0.0, f32::max);
            (n.norm() / longest > 1e-5).then(|| {
                let n = n.normalize();
                (n, n.dot(&a.coords))
            })
        })
        .collect()
}

#[test]
fn every_category_yields_watertight_distinct_deterministic_instances() {
    assert!(Category::ALL.len() >= 15);
    for category in Category::ALL {
        let mut canonical_forms = Vec::new();
        for instance in 0..4 {
            let mesh = category.generate(instance, 7).unwrap();
            let report = check(&mesh).unwrap();
            assert!(report.is_watertight(), "{category} {instance}: {} open edges", report.unmatched_edges);
            assert!(report.signed_volume > 0.0, "{category} {instance} is inside out");
            let parts = Solid::new(&mesh).unwrap().part_count();
            let expected_parts = if matches!(category, Category::Mug | Category::Hammer) { 2 } else { 1 };
            assert_eq!(parts, expected_parts, "{category} {instance}");
            assert!(
                category.generate(instance, 7).unwrap() == mesh,
                "{category} {instance} is not deterministic"
            );
            canonical_forms.push(canonicalize(&mesh).unwrap());
        }
        for i in 0..canonical_forms.len() {
            for j in 0..i {
                assert!(
                    canonical_forms[i] != canonical_forms[j],
                    "{category}: instances {i} and {j} are the same"
                );
            }
        }
        assert!(
            category.generate(0, 8).unwrap() != category.generate(0, 7).unwrap(),
            "{category} ignores the seed"
        );
    }
}

#[test]
fn surfaces_face_outward() {
    // Just off each face, outside the solid on the normal's side and inside on the other.
    for category in Category::ALL {
        let mesh = canonicalize(&category.generate(1, 3).unwrap()).unwrap();
        let solid = Solid::new(&mesh).unwrap();
        let cloud = sample_surface(&mesh, &SamplingParams { points: 300, oversampling: 2 }, 5).unwrap();
        let eps = 2e-3;
        let wrong = cloud
            .points
            .iter()
            .zip(&cloud.normals)
            .filter(|(p, n)| solid.contains(&(*p + *n * eps)) || !solid.contains(&(*p - *n * eps)))
            .count();
        assert!(wrong <= 3, "{category}: {wrong} of 300 samples face inward");
    }
}

#[test]
fn canonical_meshes_fit_the_unit_sphere_and_entries_their_scale() {
    for category in Category::ALL {
        let canonical = canonicalize(&category.generate(2, 0).unwrap()).unwrap();
        let r = max_radius(&canonical);
        assert!((r - 1.0).abs() < 1e-5, "{category}: farthest vertex at {r}");
    }
    assert_eq!(SCALES, [0.06, 0.08, 0.10, 0.12, 0.15]);
    for (scale, id) in SCALES.iter().zip(["s0.06", "s0.08", "s0.10", "s0.12", "s0.15"]) {
        let e = entry(&format!("bottle-001-{id}"));
        assert_eq!(e.scale, *scale);
        let r = max_radius(&e.scaled_mesh().unwrap());
        assert!((r - scale).abs() < 1e-6 * scale.max(1.0), "{id}: radius {r}");
    }
}

#[test]
fn bundled_set_has_every_category_at_the_five_scales() {
    let set = bundled_set();
    assert_eq!(set.objects.len(), Category::ALL.len() * BUNDLED_INSTANCES as usize * SCALES.len());
    let mut by_object: BTreeMap<&str, Vec<&ManifestEntry>> = BTreeMap::new();
    for e in &set.objects {
        by_object.entry(&e.object).or_default().push(e);
    }
    for (object, entries) in &by_object {
        let scales: Vec<f32> = entries.iter().map(|e| e.scale).collect();
        assert_eq!(scales, SCALES, "{object}");
        assert!(entries.iter().all(|e| e.split == entries[0].split), "{object}: scales in different splits");
    }
    let categories: BTreeSet<&str> = set.objects.iter().map(|e| e.category.as_str()).collect();
    assert_eq!(categories.len(), Category::ALL.len());
}

#[test]
fn splits_are_disjoint_cover_everything_and_are_stable() {
    let set = bundled_set();
    let objects: BTreeSet<(&str, &str)> =
        set.objects.iter().map(|e| (e.category.as_str(), e.object.as_str())).collect();
    let params = SplitParams::default();
    let splits = assign_splits(objects.iter().copied(), &params);
    // Cover: every object has exactly one split (a map), and nothing else is in it.
    assert_eq!(splits.len(), objects.len());
    // Stable: the same seed gives the same split whatever the order; another seed differs.
    assert_eq!(assign_splits(objects.iter().rev().copied(), &params), splits);
    let other = assign_splits(objects.iter().copied(), &SplitParams { seed: 1, ..params.clone() });
    assert_ne!(other, splits);

    let mut per_category: BTreeMap<&str, BTreeSet<Split>> = BTreeMap::new();
    for &(c, o) in &objects {
        per_category.entry(c).or_default().insert(splits[o]);
    }
    let unseen: Vec<_> = per_category.iter().filter(|(_, s)| s.contains(&Split::UnseenCategory)).collect();
    assert_eq!(unseen.len(), 3, "round(0.2 * 17) categories held out");
    for (c, s) in &per_category {
        if s.contains(&Split::UnseenCategory) {
            assert_eq!(s.len(), 1, "{c}: a held-out category is held out whole");
        } else {
            assert_eq!(*s, BTreeSet::from([Split::Train, Split::UnseenObject]), "{c}");
            let held = objects.iter().filter(|(cc, o)| cc == c && splits[o] == Split::UnseenObject).count();
            assert_eq!(held, 2, "{c}: round(0.25 * 8) objects held out");
        }
    }
    // The bundled manifest carries exactly these splits.
    assert!(set.objects.iter().all(|e| e.split == splits[e.object.as_str()]));
    assert!(bundled_set() == set, "the bundled set is not deterministic");
}

#[test]
fn convex_pieces_are_convex_and_cover_the_volume() {
    let params = DecompositionParams::default();
    // (object, least tightness: the fraction of the pieces' volume inside the mesh). VHACD's
    // axis-aligned cuts leave part of a bowl's or a mug's cavity filled, hence their bounds.
    let cases = [
        (Category::Mug, 1, 0.8),
        (Category::Bowl, 0, 0.75),
        (Category::Torus, 2, 0.9),
        (Category::LShape, 1, 0.9),
    ];
    for (category, instance, tightness_bound) in cases {
        let mesh = canonicalize(&category.generate(instance, 0).unwrap()).unwrap();
        let started = std::time::Instant::now();
        let pieces = decompose(&mesh, &params).unwrap();
        let elapsed = started.elapsed();
        assert!(pieces.len() > 1, "{category}: a concave object needs several pieces");
        assert!(pieces.len() <= params.max_pieces as usize, "{category}: {} pieces", pieces.len());
        let piece_planes: Vec<_> = pieces.iter().map(planes).collect();
        for (piece, planes) in pieces.iter().zip(&piece_planes) {
            assert!(piece.is_watertight());
            let worst = piece
                .vertices
                .iter()
                .flat_map(|p| planes.iter().map(move |(n, d)| n.dot(&p.coords) - d))
                .fold(f32::NEG_INFINITY, f32::max);
            assert!(worst < 1e-4, "{category}: a piece has a vertex {worst} outside one of its faces");
        }

        // Uniform samples of the unit sphere's bounding cube, classified against both.
        let solid = Solid::new(&mesh).unwrap();
        let in_pieces = |p: &Point3<f32>| {
            piece_planes.iter().any(|pl| pl.iter().all(|(n, d)| n.dot(&p.coords) - d <= 1e-4))
        };
        let rng = &mut ChaCha8Rng::seed_from_u64(11);
        let (mut in_mesh, mut in_both, mut in_any_piece) = (0usize, 0usize, 0usize);
        for _ in 0..40_000 {
            let p = Point3::from(Vector3::from_fn(|_, _| rng.random_range(-1.0f32..1.0)));
            let (m, c) = (solid.contains(&p), in_pieces(&p));
            in_mesh += usize::from(m);
            in_any_piece += usize::from(c);
            in_both += usize::from(m && c);
        }
        let coverage = in_both as f64 / in_mesh as f64;
        let tightness = in_both as f64 / in_any_piece as f64;
        println!(
            "{category} {instance}: {} pieces, coverage {coverage:.4}, tightness {tightness:.3}, {elapsed:.2?}",
            pieces.len()
        );
        assert!(coverage >= COVERAGE, "{category}: pieces cover only {coverage:.4} of the volume");
        assert!(
            tightness >= tightness_bound,
            "{category}: only {tightness:.3} of the pieces' volume is inside the mesh"
        );
    }
}

#[test]
fn convex_objects_are_their_own_single_piece() {
    for category in [Category::Box, Category::Cylinder, Category::Ellipsoid, Category::ConvexPolytope] {
        let mesh = canonicalize(&category.generate(0, 0).unwrap()).unwrap();
        let pieces = decompose(&mesh, &DecompositionParams::default()).unwrap();
        assert_eq!(pieces.len(), 1, "{category}");
        assert!((pieces[0].signed_volume() - mesh.signed_volume()).abs() < 1e-3 * mesh.signed_volume());
    }
}

#[test]
fn decomposition_cache_hits_and_recovers_from_corruption() {
    let dir = tempfile::tempdir().unwrap();
    let cache = DecompositionCache::new(dir.path().join("convex"));
    let params = DecompositionParams { resolution: 32, ..Default::default() };
    let mesh = canonicalize(&Category::TShape.generate(0, 0).unwrap()).unwrap();

    let (first, status) = cache.pieces(&mesh, &params).unwrap();
    assert_eq!(status, CacheStatus::Computed);
    let (second, status) = cache.pieces(&mesh, &params).unwrap();
    assert_eq!(status, CacheStatus::Hit);
    assert!(first == second, "a hit must return what was computed");

    // A half-written or garbled file is recomputed and replaced, never trusted.
    let path = cache.path_for(&mesh, &params);
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let (third, status) = cache.pieces(&mesh, &params).unwrap();
    assert_eq!(status, CacheStatus::Recomputed);
    assert!(third == first, "recomputing must give the same pieces");
    assert_eq!(cache.pieces(&mesh, &params).unwrap().1, CacheStatus::Hit);

    // Other parameters are another key; only finished entries are left in the directory.
    let other = DecompositionParams { resolution: 24, ..params };
    assert_eq!(cache.pieces(&mesh, &other).unwrap().1, CacheStatus::Computed);
    let files: Vec<_> = std::fs::read_dir(cache.dir()).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(files.len(), 2);
    assert!(files.iter().all(|p| p.extension().is_some_and(|e| e == "json")));
}

#[test]
fn a_fresh_cache_reads_back_what_it_stored() {
    // VHACD splits this T into parts among which are slivers flat to rounding: the pieces
    // written must be ones the cache's own check accepts, or every later read recomputes.
    let dir = tempfile::tempdir().unwrap();
    let cache = DecompositionCache::new(dir.path());
    let params = DecompositionParams::default();
    let mesh = entry("t_shape-005-s0.06").canonical_mesh().unwrap();
    let (stored, status) = cache.pieces(&mesh, &params).unwrap();
    assert_eq!(status, CacheStatus::Computed);
    for piece in &stored {
        check(piece).unwrap();
    }
    let (read, status) = cache.pieces(&mesh, &params).unwrap();
    assert_eq!(status, CacheStatus::Hit, "the stored entry was refused on reading");
    assert!(read == stored);
}

#[test]
fn point_clouds_lie_on_the_surface_with_outward_unit_normals() {
    let params = SamplingParams::default();
    for id in ["mug-002-s0.10", "torus-001-s0.06", "box-000-s0.15", "hammer-004-s0.12"] {
        let e = entry(id);
        let mesh = e.scaled_mesh().unwrap();
        let cloud = e.point_cloud(&params).unwrap();
        assert_eq!(cloud.points.len(), 2048, "{id}");
        assert_eq!(cloud.normals.len(), 2048, "{id}");
        assert!(e.point_cloud(&params).unwrap() == cloud, "{id}: not deterministic");
        let solid = Solid::new(&mesh).unwrap();
        let eps = 1e-3 * e.scale;
        let mut inward = 0;
        for (p, n) in cloud.points.iter().zip(&cloud.normals) {
            assert!(solid.distance_to_surface(p) < 1e-5 * e.scale, "{id}: {p} is off the surface");
            assert!((n.norm() - 1.0).abs() < 1e-5, "{id}: normal of length {}", n.norm());
            // Buried samples of a compound (a handle's end inside the wall) are dropped.
            assert!(
                !solid.contains(&(p - n * eps)) || !solid.contains(&(p + n * eps)),
                "{id}: {p} is buried"
            );
            if solid.contains(&(p + n * eps)) || !solid.contains(&(p - n * eps)) {
                inward += 1;
            }
        }
        assert!(inward <= 20, "{id}: {inward} of 2048 normals do not point outward");
    }
}

#[test]
fn farthest_point_sampling_spreads_points() {
    let mesh = canonicalize(&Category::Bottle.generate(0, 0).unwrap()).unwrap();
    let reference =
        sample_surface(&mesh, &SamplingParams { points: 4000, oversampling: 1 }, 1).unwrap().points;
    // The largest distance from any reference point to the cloud: how big a hole it leaves.
    let hole = |cloud: &[Point3<f32>]| {
        reference
            .iter()
            .map(|r| cloud.iter().map(|c| (r - c).norm()).fold(f32::INFINITY, f32::min))
            .fold(0.0, f32::max)
    };
    let random = sample_surface(&mesh, &SamplingParams { points: 256, oversampling: 1 }, 2).unwrap();
    let spread = sample_surface(&mesh, &SamplingParams { points: 256, oversampling: 8 }, 2).unwrap();
    let (h_random, h_spread) = (hole(&random.points), hole(&spread.points));
    assert!(h_spread < 0.7 * h_random, "farthest point sampling leaves holes of {h_spread} vs {h_random}");
}

#[test]
fn prepare_gives_mesh_pieces_and_cloud_at_the_entrys_scale() {
    let dir = tempfile::tempdir().unwrap();
    let cache = DecompositionCache::new(dir.path());
    let e = entry("l_shape-005-s0.08");
    let params = ObjectParams {
        decomposition: DecompositionParams { resolution: 32, ..Default::default() },
        ..Default::default()
    };
    let object = e.prepare(&params, &cache).unwrap();
    assert_eq!(object.id, e.id);
    assert!((max_radius(&object.mesh) - 0.08).abs() < 1e-6);
    assert!(object.cloud == e.point_cloud(&params.sampling).unwrap(), "prepare and point_cloud differ");
    assert!(
        object.pieces == e.convex_pieces(&params.decomposition, &cache).unwrap(),
        "prepare and convex_pieces differ"
    );
    // Pieces are hulls of clipped patches of the surface, so they stay in its bounding sphere.
    assert!(object.pieces.iter().all(|p| max_radius(p) <= 0.08 * (1.0 + 1e-4)));
    // Another scale of the same object reuses the cache entry: still one file.
    entry("l_shape-005-s0.15").convex_pieces(&params.decomposition, &cache).unwrap();
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn manifests_round_trip_and_refuse_what_they_cannot_read() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("set.json");
    let set = bundled_set();
    set.save(&path).unwrap();
    assert!(Manifest::load(&path).unwrap() == set, "the manifest changed on the way");

    let json = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, json.replacen("\"version\": 1", "\"version\": 2", 1)).unwrap();
    let err = Manifest::load(&path).unwrap_err().to_string();
    assert!(err.contains("set.json") && err.contains("version 2"), "{err}");

    let mut dup = set.objects[..2].to_vec();
    dup[1].id = dup[0].id.clone();
    assert!(Manifest::new(dup).unwrap_err().to_string().contains("duplicate"));
    assert!(set.get("teapot-000-s0.10").is_err());
}

/// Writes `text` to `dir/name`, creating folders.
fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, text).unwrap();
    path
}

/// The mesh's triangles as exact corner coordinates, each rotated to start at its smallest
/// corner (keeping its orientation), sorted: equal for two meshes that differ only in how
/// their vertices are numbered.
fn triangles(mesh: &Mesh) -> Vec<[[u32; 3]; 3]> {
    let mut out: Vec<_> = (0..mesh.faces.len())
        .map(|i| {
            let mut t = mesh.triangle(i).map(|p| p.coords.map(f32::to_bits).into());
            let first = (0..3).min_by_key(|&k| t[k]).unwrap_or(0);
            t.rotate_left(first);
            t
        })
        .collect();
    out.sort();
    out
}

fn obj_text(mesh: &Mesh) -> String {
    let mut out = Vec::new();
    mesh.write_obj(&mut out).unwrap();
    String::from_utf8(out).unwrap()
}

#[test]
fn mesh_import_errors_name_the_file_and_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases = [
        (write(d, "points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n"), "no faces"),
        (write(d, "nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\n"), "NaN"),
        (write(d, "inf.obj", "v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n"), "infinite"),
        (write(d, "flat.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n"), "zero volume"),
        (
            write(
                d,
                "line.stl",
                "solid l\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 1 1\nvertex 2 2 2\nendloop\nendfacet\nendsolid l\n",
            ),
            "collinear",
        ),
        (write(d, "bad_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"), "OBJ"),
        (write(d, "garbage.stl", "solid x\nthis is not an stl\n"), "STL"),
        (write(d, "notes.txt", "hello"), "unsupported"),
        (d.join("missing.obj"), "No such file"),
    ];
    for (path, problem) in &cases {
        let err = load_mesh(path).unwrap_err().to_string();
        let name = path.file_name().unwrap().to_str().unwrap();
        assert!(
            err.contains(name) && err.contains(problem),
            "{name}: {err:?} should name the file and {problem:?}"
        );
    }
}

#[test]
fn open_meshes_only_warn_and_inside_out_ones_are_flipped() {
    let dir = tempfile::tempdir().unwrap();
    let cube = Category::Box.generate(0, 0).unwrap();
    let mut open = cube.clone();
    open.faces.pop();
    let path = write(dir.path(), "open.obj", &obj_text(&open));
    let loaded = load_mesh(&path).unwrap();
    assert!(!loaded.is_watertight());

    let path = write(dir.path(), "inside_out.obj", &obj_text(&cube.clone().flipped()));
    let loaded = load_mesh(&path).unwrap();
    assert!((loaded.signed_volume() - cube.signed_volume()).abs() < 1e-6);
}

#[test]
fn obj_export_round_trips_through_import() {
    let dir = tempfile::tempdir().unwrap();
    for id in ["mug-001-s0.10", "superellipsoid-003-s0.06", "cross-000-s0.12"] {
        let mesh = entry(id).scaled_mesh().unwrap();
        let path = write(dir.path(), &format!("{id}.obj"), &obj_text(&mesh));
        let back = load_mesh(&path).unwrap();
        assert_eq!(back.vertices.len(), mesh.vertices.len(), "{id}");
        assert!(triangles(&back) == triangles(&mesh), "{id}: the imported triangles differ");
    }
}

#[test]
fn import_tree_takes_categories_from_folders_and_collects_every_problem() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cube = Category::Box.generate(0, 0).unwrap();
    let mut open = Category::Cylinder.generate(0, 0).unwrap();
    open.faces.truncate(open.faces.len() - 3);
    write(d, "mugs/a.obj", &obj_text(&Category::Mug.generate(0, 0).unwrap()));
    write(d, "mugs/b.OBJ", &obj_text(&cube));
    write(d, "cans/open.obj", &obj_text(&open));
    write(d, "cans/README.md", "ignored");
    write(d, "broken/nan.obj", "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");

    let report = import_tree(d, &SplitParams::default()).unwrap();
    assert_eq!(report.files, 4);
    assert_eq!(report.refused.len(), 1);
    assert!(report.refused[0].to_string().contains("nan.obj"));
    assert_eq!(report.open_meshes.len(), 1);
    assert!(report.open_meshes[0].ends_with("cans/open.obj"));
    let objects: BTreeSet<(&str, &str)> =
        report.manifest.objects.iter().map(|e| (e.category.as_str(), e.object.as_str())).collect();
    assert_eq!(objects, BTreeSet::from([("cans", "cans-open"), ("mugs", "mugs-a"), ("mugs", "mugs-b")]));
    assert_eq!(report.manifest.objects.len(), 3 * SCALES.len());

    // Saved beside the meshes, the manifest stores relative paths and loads back the same.
    let path = d.join("manifest.json");
    report.manifest.save(&path).unwrap();
    assert!(std::fs::read_to_string(&path).unwrap().contains("\"mugs/a.obj\""));
    let loaded = Manifest::load(&path).unwrap();
    assert!(loaded == report.manifest, "the imported manifest changed on the way");
    let e = loaded.get("mugs-b-s0.12").unwrap();
    assert!(matches!(e.source, Source::Mesh { .. }));
    assert!((max_radius(&e.scaled_mesh().unwrap()) - 0.12).abs() < 1e-6);
}
