//! The hand model: URDF loading and its errors, forward kinematics against poses worked out by
//! hand, CPU against candle, the SDF against brute force, gradients against finite differences.

use std::f64::consts::FRAC_PI_2;
use std::path::Path;

use candle_core::{DType, Device, Tensor, Var};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3, convert};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unidex_common::hand::tensor_hand::{frames_to_isometries, root_tensors};
use unidex_common::hand::{
    Actuation, HandError, HandModel, HandPoints, HandSdf, Kinematics, Primitive, TensorHand, load_urdf,
    parse_urdf, points_in_world,
};

const JOINTS: [&str; 22] = [
    "FFJ3", "FFJ2", "FFJ1", "FFJ0", "MFJ3", "MFJ2", "MFJ1", "MFJ0", "RFJ3", "RFJ2", "RFJ1", "RFJ0", "LFJ4",
    "LFJ3", "LFJ2", "LFJ1", "LFJ0", "THJ4", "THJ3", "THJ2", "THJ1", "THJ0",
];

fn hand() -> (HandModel, HandPoints) {
    let model = HandModel::shadow_hand();
    let points = HandPoints::shadow_hand(&model).unwrap();
    (model, points)
}

/// World fingertips (ff, mf, rf, lf, th) for named joint values, root at `root`.
fn tips(
    model: &HandModel,
    points: &HandPoints,
    root: Isometry3<f64>,
    set: &[(&str, f64)],
) -> Vec<Point3<f64>> {
    let mut q = vec![0.0; model.dof()];
    for (name, v) in set {
        q[model.joint_index(name).unwrap()] = *v;
    }
    let kin = Kinematics::<f64>::new(model);
    let mut poses = vec![Isometry3::identity(); kin.link_count()];
    kin.forward(&root, &q, &mut poses).unwrap();
    let mut out = Vec::new();
    points_in_world(&poses, &points.fingertips, &mut out);
    out
}

fn assert_close(a: &Point3<f64>, b: [f64; 3], tol: f64, what: &str) {
    let d = (a - Point3::from(b)).norm();
    assert!(d < tol, "{what}: got {a:?}, expected {b:?} (off by {d:e})");
}

#[test]
fn bundled_hand_has_the_shadow_hand_structure() {
    let (model, points) = hand();
    let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, JOINTS, "22 finger joints in the documented order");
    assert_eq!(model.links.len(), 23);
    assert_eq!(model.links[0].name, "palm");
    assert_eq!(model.parent_name(model.link_index("lfknuckle").unwrap()), Some("lfmetacarpal"));
    for f in ["FF", "MF", "RF", "LF"] {
        let j0 = &model.joints[model.joint_index(&format!("{f}J0")).unwrap()];
        let m = j0.mimic.expect("J0 follows J1");
        assert_eq!(model.joints[m.leader].name, format!("{f}J1"));
        assert!((m.multiplier - 1.14).abs() < 1e-12 && m.offset == 0.0);
    }
    let th4 = &model.joints[model.joint_index("THJ4").unwrap()];
    assert_eq!((th4.lower, th4.upper, th4.effort), (-1.047, 1.047, 2.37));
    assert_eq!(th4.axis.into_inner(), Vector3::new(0.0, 0.0, -1.0));
    let total_mass: f64 = model.links.iter().map(|l| l.mass).sum();
    assert!(
        (total_mass
            - (0.3 + 4.0 * (0.008 + 0.014 + 0.012 + 0.010) + 0.075 + 0.01 + 0.016 + 0.002 + 0.016 + 0.016))
            .abs()
            < 1e-9
    );
    assert_eq!(points.fingertip_names, ["ff", "mf", "rf", "lf", "th"]);
    assert!((130..=150).contains(&points.contact_candidates.len()), "about 140 contact candidates");
    assert!((17..=21).contains(&points.keypoints.len()), "about 19 keypoints");
}

#[test]
fn actuation_has_24_actuators_and_applies_the_tendon_coupling() {
    let (model, _) = hand();
    let act = Actuation::new(&model);
    assert_eq!(act.len(), 24);
    assert_eq!(act.finger_count(), 18);
    let names: Vec<&str> = act.actuators.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(&names[..6], ["root_x", "root_y", "root_z", "root_rx", "root_ry", "root_rz"]);
    assert!(!names.contains(&"FFJ0") && names.contains(&"FFJ1") && names.contains(&"LFJ4"));
    let mut finger = vec![0.0f64; 18];
    let ff1 = act.finger_joints().iter().position(|&j| model.joints[j].name == "FFJ1").unwrap();
    let mf1 = act.finger_joints().iter().position(|&j| model.joints[j].name == "MFJ1").unwrap();
    finger[ff1] = 0.5;
    finger[mf1] = 1.5; // 1.14 · 1.5 = 1.71 exceeds the J0 range: clamped to 1.571
    let mut q = vec![0.0; 22];
    act.expand(&finger, &mut q).unwrap();
    assert!((q[model.joint_index("FFJ1").unwrap()] - 0.5).abs() < 1e-12);
    assert!((q[model.joint_index("FFJ0").unwrap()] - 0.57).abs() < 1e-12);
    assert!((q[model.joint_index("MFJ0").unwrap()] - 1.571).abs() < 1e-12);
    assert!(matches!(act.expand(&finger[..17], &mut q), Err(HandError::Shape { .. })));
}

#[test]
fn fk_zero_pose_matches_the_model_by_hand() {
    let (model, points) = hand();
    let t = tips(&model, &points, Isometry3::identity(), &[]);
    let finger = 0.045 + 0.025 + 0.026;
    assert_close(&t[0], [0.033, 0.0, 0.095 + finger], 1e-12, "ff tip");
    assert_close(&t[1], [0.011, 0.0, 0.099 + finger], 1e-12, "mf tip");
    assert_close(&t[2], [-0.011, 0.0, 0.095 + finger], 1e-12, "rf tip");
    assert_close(&t[3], [-0.034, 0.0, 0.088 + finger], 1e-12, "lf tip");
    let th = 0.038 + 0.032 + 0.0275; // along thbase z, which is rotated 0.785 about +y
    assert_close(&t[4], [0.034 + th * 0.785f64.sin(), -0.009, 0.029 + th * 0.785f64.cos()], 1e-12, "th tip");
}

#[test]
fn fk_single_joint_bends_match_by_hand() {
    let (model, points) = hand();
    let id = Isometry3::identity();
    // Flexing FFJ2 by 90° swings the whole finger from +z to −y (towards the palm side).
    let t = tips(&model, &points, id, &[("FFJ2", FRAC_PI_2)]);
    assert_close(&t[0], [0.033, -0.096, 0.095], 1e-12, "FFJ2 = 90°");
    assert_close(&t[1], [0.011, 0.0, 0.195], 1e-12, "other fingers stay");
    // FFJ1 bends at the middle phalanx, 0.045 above the knuckle.
    let t = tips(&model, &points, id, &[("FFJ1", FRAC_PI_2)]);
    assert_close(&t[0], [0.033, -0.051, 0.14], 1e-12, "FFJ1 = 90°");
    // FFJ3 abducts about +y: the tip moves towards +x.
    let a = 0.3f64;
    let t = tips(&model, &points, id, &[("FFJ3", a)]);
    assert_close(&t[0], [0.033 + 0.096 * a.sin(), 0.0, 0.095 + 0.096 * a.cos()], 1e-12, "FFJ3 = 0.3");
    // THJ0 = −90° folds the distal phalanx about its +y axis towards −x of thbase.
    let t = tips(&model, &points, id, &[("THJ0", -FRAC_PI_2)]);
    let (x, z) = (-0.0275, 0.070); // tip in thbase frame
    let (s, c) = 0.785f64.sin_cos();
    assert_close(&t[4], [0.034 + x * c + z * s, -0.009, 0.029 - x * s + z * c], 1e-12, "THJ0 = -90°");
    // LFJ4 rotates the metacarpal about (0.571, 0, 0.821): Rodrigues by hand.
    let angle = 0.6f64;
    let k = Vector3::new(0.571, 0.0, 0.821).normalize();
    let v = Vector3::new(-0.017, 0.0, 0.044 + 0.096); // lf tip relative to the metacarpal origin
    let rotated = v * angle.cos() + k.cross(&v) * angle.sin() + k * k.dot(&v) * (1.0 - angle.cos());
    let t = tips(&model, &points, id, &[("LFJ4", angle)]);
    assert_close(&t[3], [-0.017 + rotated.x, rotated.y, 0.044 + rotated.z], 1e-12, "LFJ4 = 0.6");
    // The root pose moves everything rigidly.
    let root = Isometry3::from_parts(
        Translation3::new(1.0, 2.0, 3.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), FRAC_PI_2),
    );
    let t = tips(&model, &points, root, &[]);
    assert_close(&t[0], [1.0 - 0.0, 2.0 + 0.033, 3.0 + 0.191], 1e-12, "root moved and turned 90° about z");
}

fn random_batch(model: &HandModel, b: usize, seed: u64) -> (Vec<Isometry3<f64>>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let roots = (0..b)
        .map(|_| {
            let t = Vector3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
            );
            let axis = Vector3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            );
            Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_scaled_axis(axis))
        })
        .collect();
    let joints = (0..b).flat_map(|_| model.sample_joints(&mut rng)).collect();
    (roots, joints)
}

#[test]
fn fk_batched_equals_unbatched_and_f32_tracks_f64() {
    let (model, _) = hand();
    let b = 200; // above the parallel threshold
    let (roots, joints) = random_batch(&model, b, 7);
    let kin = Kinematics::<f64>::new(&model);
    let l = kin.link_count();
    let mut batch = vec![Isometry3::identity(); b * l];
    kin.forward_batch(&roots, &joints, &mut batch).unwrap();
    let k32 = Kinematics::<f32>::new(&model);
    let roots32: Vec<Isometry3<f32>> = roots.iter().map(|r| convert(*r)).collect();
    let joints32: Vec<f32> = joints.iter().map(|&q| q as f32).collect();
    let mut batch32 = vec![Isometry3::identity(); b * l];
    k32.forward_batch(&roots32, &joints32, &mut batch32).unwrap();
    let mut one = vec![Isometry3::identity(); l];
    for i in 0..b {
        kin.forward(&roots[i], &joints[i * 22..(i + 1) * 22], &mut one).unwrap();
        for k in 0..l {
            assert_eq!(one[k], batch[i * l + k], "hand {i} link {k}: batched differs from single");
            let d = (batch32[i * l + k].translation.vector
                - convert::<_, Vector3<f32>>(batch[i * l + k].translation.vector))
            .norm();
            assert!(d < 1e-6, "f32 link origin off by {d} m");
        }
    }
    assert!(matches!(kin.forward_batch(&roots, &joints[1..], &mut batch), Err(HandError::Shape { .. })));
}

#[test]
fn candle_fk_agrees_with_cpu_fk() {
    let (model, points) = hand();
    let b = 32;
    let (roots, joints) = random_batch(&model, b, 11);
    let kin = Kinematics::<f64>::new(&model);
    let l = kin.link_count();
    let mut cpu = vec![Isometry3::identity(); b * l];
    kin.forward_batch(&roots, &joints, &mut cpu).unwrap();
    for (dtype, tol) in [(DType::F64, 1e-12), (DType::F32, 1e-6)] {
        let dev = Device::Cpu;
        let th = TensorHand::new(&model, &dev, dtype).unwrap();
        let (rot, trans) = root_tensors(&roots, &dev, dtype).unwrap();
        let q = Tensor::from_vec(joints.clone(), (b, 22), &dev).unwrap().to_dtype(dtype).unwrap();
        let frames = th.forward(&rot, &trans, &q).unwrap();
        for link in 0..l {
            let got = frames_to_isometries(&frames, link).unwrap();
            for i in 0..b {
                let want = cpu[i * l + link];
                let dt = (got[i].translation.vector - want.translation.vector).norm();
                let dr = got[i].rotation.angle_to(&want.rotation);
                assert!(
                    dt < tol && dr < 10.0 * tol,
                    "{dtype:?} link {link} hand {i}: off by {dt} m, {dr} rad"
                );
            }
        }
        let tips_t = th
            .points_in_world(&frames, &points.fingertips)
            .unwrap()
            .to_dtype(DType::F64)
            .unwrap()
            .to_vec3::<f64>()
            .unwrap();
        let mut tips_c = Vec::new();
        points_in_world(&cpu[..l], &points.fingertips, &mut tips_c);
        for (t, c) in tips_t[0].iter().zip(&tips_c) {
            assert_close(c, [t[0], t[1], t[2]], tol, "fingertip, candle vs CPU");
        }
    }
}

/// Dense samples of every primitive's surface, in world coordinates, for one hand.
fn surface_samples(model: &HandModel, poses: &[Isometry3<f64>], spacing: f64) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    for (link, l) in model.links.iter().enumerate() {
        for prim in &l.collision {
            match prim {
                Primitive::Capsule { a, b, radius } => {
                    let axis = b - a;
                    let (u, v) = orthonormal(&axis.normalize());
                    let rings = (axis.norm() / spacing).ceil() as usize + 1;
                    let around = (std::f64::consts::TAU * radius / spacing).ceil() as usize;
                    for i in 0..=rings {
                        let c = a + axis * (i as f64 / rings as f64);
                        for k in 0..around {
                            let t = k as f64 / around as f64 * std::f64::consts::TAU;
                            out.push(poses[link] * (c + (u * t.cos() + v * t.sin()) * *radius));
                        }
                    }
                    // Hemispherical caps: a sphere's worth of points at each end.
                    for end in [a, b] {
                        for s in fibonacci_sphere(
                            (4.0 * std::f64::consts::PI * radius * radius / (spacing * spacing)) as usize + 8,
                        ) {
                            let p = end + s * *radius;
                            let t = ((p - a).dot(&axis) / axis.norm_squared()).clamp(0.0, 1.0);
                            if (p - (a + axis * t)).norm() >= radius - 1e-12 {
                                out.push(poses[link] * p);
                            }
                        }
                    }
                }
                Primitive::Cuboid { pose, half_extents: h } => {
                    let n = |e: f64| ((2.0 * e / spacing).ceil() as usize).max(1);
                    let (nx, ny, nz) = (n(h.x), n(h.y), n(h.z));
                    for i in 0..=nx {
                        for j in 0..=ny {
                            for k in 0..=nz {
                                let on_face = i == 0 || i == nx || j == 0 || j == ny || k == 0 || k == nz;
                                if on_face {
                                    let p = Point3::new(
                                        -h.x + 2.0 * h.x * i as f64 / nx as f64,
                                        -h.y + 2.0 * h.y * j as f64 / ny as f64,
                                        -h.z + 2.0 * h.z * k as f64 / nz as f64,
                                    );
                                    out.push(poses[link] * (pose * p));
                                }
                            }
                        }
                    }
                }
                other => panic!("the ShadowHand has only capsules and boxes, found {other:?}"),
            }
        }
    }
    out
}

fn orthonormal(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let u = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() }.cross(n).normalize();
    (u, n.cross(&u))
}

fn fibonacci_sphere(n: usize) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let y = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - y * y).sqrt();
            let t = golden * i as f64;
            Vector3::new(r * t.cos(), y, r * t.sin())
        })
        .collect()
}

/// Inside test by the primitives' definitions (within the radius of the axis, within the box).
fn inside(model: &HandModel, poses: &[Isometry3<f64>], p: &Point3<f64>) -> bool {
    model.links.iter().enumerate().any(|(link, l)| {
        let local = poses[link].inverse() * p;
        l.collision.iter().any(|prim| match prim {
            Primitive::Capsule { a, b, radius } => {
                let ab = b - a;
                let t = ((local - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
                (local - (a + ab * t)).norm() < *radius
            }
            Primitive::Cuboid { pose, half_extents } => {
                let q = pose.inverse() * local;
                q.x.abs() < half_extents.x && q.y.abs() < half_extents.y && q.z.abs() < half_extents.z
            }
            _ => unreachable!(),
        })
    })
}

#[test]
fn sdf_sign_and_value_match_dense_sampling() {
    let (model, _) = hand();
    let sdf = HandSdf::new(&model).unwrap();
    let (roots, joints) = random_batch(&model, 3, 5);
    let kin = Kinematics::<f64>::new(&model);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let spacing = 0.0008;
    for h in 0..3 {
        let mut poses = vec![Isometry3::identity(); kin.link_count()];
        kin.forward(&roots[h], &joints[h * 22..(h + 1) * 22], &mut poses).unwrap();
        let surface = surface_samples(&model, &poses, spacing);
        let center = poses[0].translation.vector;
        let queries: Vec<Point3<f64>> = (0..300)
            .map(|_| {
                Point3::from(
                    center
                        + Vector3::new(
                            rng.random_range(-0.12..0.12),
                            rng.random_range(-0.12..0.12),
                            rng.random_range(-0.12..0.25),
                        ),
                )
            })
            .collect();
        let poses32: Vec<Isometry3<f32>> = poses.iter().map(|p| convert(*p)).collect();
        let q32: Vec<Point3<f32>> = queries.iter().map(|p| convert(*p)).collect();
        let mut d = vec![0.0; queries.len()];
        sdf.distances(&poses32, &q32, &mut d, None).unwrap();
        let (mut n_in, mut n_out) = (0, 0);
        for (q, &d) in queries.iter().zip(&d) {
            let brute = surface.iter().map(|s| (s - q).norm()).fold(f64::INFINITY, f64::min);
            if inside(&model, &poses, q) {
                n_in += 1;
                assert!(d < 0.0, "point {q:?} inside the hand has sdf {d}");
            } else {
                n_out += 1;
                assert!(d >= -1e-6, "point {q:?} outside the hand has sdf {d}");
                // Sampling resolution bounds the brute-force error.
                assert!((f64::from(d) - brute).abs() < spacing, "sdf {d} vs brute force {brute} at {q:?}");
            }
        }
        assert!(n_out > 200, "most random points are outside ({n_out})");
        let _ = n_in;
    }
    // Points placed inside on purpose: the middle of each capsule axis is at −radius.
    let kin32 = Kinematics::<f32>::new(&model);
    let mut poses = vec![Isometry3::identity(); kin32.link_count()];
    kin32.forward(&Isometry3::identity(), &[0.0; 22], &mut poses).unwrap();
    let pid = model.link_index("ffdistal").unwrap();
    let mid = poses[pid] * Point3::new(0.0, 0.0, 0.012);
    let mut d = [0.0];
    sdf.distances(&poses, &[mid], &mut d, None).unwrap();
    assert!((d[0] + 0.00705).abs() < 1e-6, "centre of the ff distal capsule: {}", d[0]);
}

#[test]
fn cpu_sdf_point_gradient_matches_finite_differences() {
    let (model, _) = hand();
    let sdf = HandSdf::new(&model).unwrap();
    let (roots, joints) = random_batch(&model, 1, 3);
    let kin = Kinematics::<f32>::new(&model);
    let mut poses = vec![Isometry3::identity(); kin.link_count()];
    let q32: Vec<f32> = joints.iter().map(|&q| q as f32).collect();
    kin.forward(&convert(roots[0]), &q32, &mut poses).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let c = poses[0].translation.vector;
    let pts: Vec<Point3<f32>> = (0..200)
        .map(|_| {
            Point3::from(
                c + Vector3::new(
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.05..0.2),
                ),
            )
        })
        .collect();
    let mut d = vec![0.0; pts.len()];
    let mut g = vec![Vector3::zeros(); pts.len()];
    sdf.distances(&poses, &pts, &mut d, Some(&mut g)).unwrap();
    let h = 1e-4f32;
    let mut checked = 0;
    for (p, grad) in pts.iter().zip(&g) {
        assert!((grad.norm() - 1.0).abs() < 1e-4, "the SDF gradient is a unit vector");
        let mut fd = Vector3::zeros();
        for k in 0..3 {
            let mut e = Vector3::zeros();
            e[k] = h;
            let (mut a, mut b) = ([0.0], [0.0]);
            sdf.distances(&poses, &[p + e], &mut a, None).unwrap();
            sdf.distances(&poses, &[p - e], &mut b, None).unwrap();
            fd[k] = (a[0] - b[0]) / (2.0 * h);
        }
        // Skip points where the nearest primitive changes within ±h (a kink of the min).
        if (fd.norm() - 1.0).abs() < 1e-2 {
            checked += 1;
            assert!((fd - grad).norm() < 2e-2, "at {p:?}: analytic {grad:?} vs finite differences {fd:?}");
        }
    }
    assert!(checked > 150, "most points are away from kinks ({checked})");
}

fn tensor_sdf_f64(th: &TensorHand, roots: &[Isometry3<f64>], joints: &Tensor, pts: &Tensor) -> Vec<Vec<f64>> {
    let (rot, trans) = root_tensors(roots, &Device::Cpu, DType::F64).unwrap();
    let frames = th.forward(&rot, &trans, joints).unwrap();
    th.sdf(&frames, pts).unwrap().to_vec2::<f64>().unwrap()
}

#[test]
fn candle_sdf_agrees_with_cpu_sdf() {
    let (model, _) = hand();
    let b = 4;
    let (roots, joints) = random_batch(&model, b, 21);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let pts: Vec<Point3<f64>> = (0..256)
        .map(|_| {
            Point3::new(
                rng.random_range(-0.25..0.25),
                rng.random_range(-0.25..0.25),
                rng.random_range(-0.25..0.4),
            )
        })
        .collect();
    let dev = Device::Cpu;
    let th = TensorHand::new(&model, &dev, DType::F64).unwrap();
    let flat: Vec<f64> = pts.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    let pts_t = Tensor::from_vec(flat, (1, 256, 3), &dev)
        .unwrap()
        .broadcast_as((b, 256, 3))
        .unwrap()
        .contiguous()
        .unwrap();
    let q = Tensor::from_vec(joints.clone(), (b, 22), &dev).unwrap();
    let tensor = tensor_sdf_f64(&th, &roots, &q, &pts_t);
    let sdf = HandSdf::new(&model).unwrap();
    let kin = Kinematics::<f32>::new(&model);
    let roots32: Vec<Isometry3<f32>> = roots.iter().map(|r| convert(*r)).collect();
    let q32: Vec<f32> = joints.iter().map(|&q| q as f32).collect();
    let mut poses = vec![Isometry3::identity(); b * kin.link_count()];
    kin.forward_batch(&roots32, &q32, &mut poses).unwrap();
    let p32: Vec<Point3<f32>> = pts.iter().map(|p| convert(*p)).collect();
    let mut cpu = vec![0.0f32; b * 256];
    sdf.distances_batch(&poses, &p32, &mut cpu).unwrap();
    for i in 0..b {
        for k in 0..256 {
            let (t, c) = (tensor[i][k], f64::from(cpu[i * 256 + k]));
            assert!((t - c).abs() < 2e-6, "hand {i} point {k}: candle {t} vs CPU {c}");
        }
    }
}

#[test]
fn candle_sdf_gradients_match_finite_differences() {
    let (model, _) = hand();
    let dev = Device::Cpu;
    let th = TensorHand::new(&model, &dev, DType::F64).unwrap();
    let (roots, joints) = random_batch(&model, 1, 8);
    // Points near the fingers, where the joints matter.
    let kin = Kinematics::<f64>::new(&model);
    let mut poses = vec![Isometry3::identity(); kin.link_count()];
    kin.forward(&roots[0], &joints, &mut poses).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let mut flat = Vec::new();
    for link in ["ffmiddle", "mfdistal", "thdistal", "lfproximal", "palm", "rfdistal"] {
        let l = model.link_index(link).unwrap();
        let p = poses[l]
            * Point3::new(
                rng.random_range(-0.02..0.02),
                rng.random_range(-0.03..0.0),
                rng.random_range(0.0..0.03),
            );
        flat.extend([p.x, p.y, p.z]);
    }
    let n = flat.len() / 3;
    let pts = Var::from_tensor(&Tensor::from_vec(flat.clone(), (1, n, 3), &dev).unwrap()).unwrap();
    let q = Var::from_tensor(&Tensor::from_vec(joints.clone(), (1, 22), &dev).unwrap()).unwrap();
    let (rot, trans) = root_tensors(&roots, &dev, DType::F64).unwrap();
    let trans = Var::from_tensor(&trans).unwrap();
    let frames = th.forward(&rot, trans.as_tensor(), q.as_tensor()).unwrap();
    let total = th.sdf(&frames, pts.as_tensor()).unwrap().sum_all().unwrap();
    let grads = total.backward().unwrap();
    let gq = grads.get(q.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f64>().unwrap();
    let gt = grads.get(trans.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f64>().unwrap();
    let gp = grads.get(pts.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f64>().unwrap();
    let eval = |q: &[f64], t: &[f64], p: &[f64]| -> f64 {
        let mut root = roots[0];
        root.translation.vector = Vector3::new(t[0], t[1], t[2]);
        let qt = Tensor::from_vec(q.to_vec(), (1, 22), &dev).unwrap();
        let pt = Tensor::from_vec(p.to_vec(), (1, n, 3), &dev).unwrap();
        tensor_sdf_f64(&th, &[root], &qt, &pt)[0].iter().sum()
    };
    let t0: Vec<f64> = roots[0].translation.vector.iter().copied().collect();
    let h = 1e-6;
    let fd = |f: &dyn Fn(f64) -> f64| (f(h) - f(-h)) / (2.0 * h);
    let mut moved = 0;
    for j in 0..22 {
        let num = fd(&|e| {
            let mut q = joints.clone();
            q[j] += e;
            eval(&q, &t0, &flat)
        });
        assert!(
            (num - gq[j]).abs() < 1e-5,
            "∂/∂{}: autodiff {} vs finite differences {num}",
            JOINTS[j],
            gq[j]
        );
        moved += usize::from(num.abs() > 1e-4);
    }
    assert!(moved >= 4, "several joints move the nearest surfaces ({moved})");
    for k in 0..3 {
        let num = fd(&|e| {
            let mut t = t0.clone();
            t[k] += e;
            eval(&joints, &t, &flat)
        });
        assert!((num - gt[k]).abs() < 1e-5, "∂/∂root_t[{k}]: autodiff {} vs {num}", gt[k]);
    }
    for k in 0..flat.len() {
        let num = fd(&|e| {
            let mut p = flat.clone();
            p[k] += e;
            eval(&joints, &t0, &p)
        });
        assert!((num - gp[k]).abs() < 1e-5, "∂/∂point[{k}]: autodiff {} vs {num}", gp[k]);
    }
}

#[test]
fn contact_candidates_lie_on_the_hand_and_keypoints_are_spread() {
    let (model, points) = hand();
    let sdf = HandSdf::new(&model).unwrap();
    let kin = Kinematics::<f32>::new(&model);
    let mut poses = vec![Isometry3::identity(); kin.link_count()];
    kin.forward(&Isometry3::identity(), &[0.0; 22], &mut poses).unwrap();
    let mut world = Vec::new();
    points_in_world(&poses, &points.contact_candidates, &mut world);
    let mut d = vec![0.0; world.len()];
    sdf.distances(&poses, &world, &mut d, None).unwrap();
    for (i, d) in d.iter().enumerate() {
        assert!(d.abs() < 1e-4, "contact candidate {i} is {d} m from the hand surface");
    }
    points_in_world(&poses, &points.keypoints, &mut world);
    for i in 0..world.len() {
        for j in 0..i {
            let dist = (world[i] - world[j]).norm();
            assert!(dist >= 0.0199, "keypoints {i} and {j} are only {dist} m apart at the zero pose");
        }
    }
}

// ---- URDF errors: each names the file, the element and the problem. ----

const MINI: &str = r#"<robot name="mini">
  <link name="base"><collision><geometry><box size="0.02 0.02 0.02"/></geometry></collision></link>
  <link name="tip"><collision><geometry><capsule radius="0.01" length="0.03"/></geometry></collision></link>
  <joint name="J1" type="revolute"><parent link="base"/><child link="tip"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1" effort="1" velocity="1"/></joint>
</robot>"#;

fn urdf_error(text: &str) -> String {
    let err = parse_urdf(text, Path::new("bad_hand.urdf"), None).expect_err("the URDF is broken");
    let msg = err.to_string();
    assert!(msg.contains("bad_hand.urdf"), "error names the file: {msg}");
    msg
}

#[test]
fn a_minimal_user_urdf_loads() {
    let model = parse_urdf(MINI, Path::new("mini.urdf"), None).unwrap();
    assert_eq!(model.dof(), 1);
    assert_eq!(model.links.len(), 2);
    assert!(matches!(model.links[1].collision[0], Primitive::Capsule { .. }));
}

#[test]
fn urdf_errors_name_the_element_and_the_problem() {
    let m = urdf_error(&MINI.replace(r#"<parent link="base"/>"#, r#"<parent link="bse"/>"#));
    assert!(m.contains(r#"joint "J1""#) && m.contains(r#"parent link "bse" is not defined"#), "{m}");
    let m = urdf_error(&MINI.replace(r#"<axis xyz="1 0 0"/>"#, r#"<axis xyz="0 0 0"/>"#));
    assert!(m.contains(r#"joint "J1""#) && m.contains("axis") && m.contains("zero"), "{m}");
    let m = urdf_error(&MINI.replace(r#"<limit lower="0" upper="1" effort="1" velocity="1"/>"#, ""));
    assert!(m.contains(r#"joint "J1""#) && m.contains("<limit"), "{m}");
    let m = urdf_error(&MINI.replace(
        "</robot>",
        r#"<joint name="J2" type="fixed"><parent link="tip"/><child link="base"/></joint></robot>"#,
    ));
    assert!(m.contains("cycle"), "{m}");
    let m = urdf_error(&MINI.replace("</robot>", r#"<link name="stray"/></robot>"#));
    assert!(m.contains("2 root links") && m.contains("stray"), "{m}");
    let m = urdf_error(&MINI.replace("</robot>", r#"<link name="tip"/></robot>"#));
    assert!(m.contains(r#"link "tip""#) && m.contains("twice"), "{m}");
    let m = urdf_error(&MINI.replace(r#"type="revolute""#, r#"type="floating""#));
    assert!(m.contains(r#"joint "J1""#) && m.contains("not supported"), "{m}");
    let m = urdf_error(&MINI.replace("<axis", r#"<mimic joint="J9"/><axis"#));
    assert!(m.contains("<mimic>") && m.contains("J9"), "{m}");
    let m = urdf_error(
        &MINI
            .replace(r#"<capsule radius="0.01" length="0.03"/>"#, r#"<mesh filename="meshes/missing.obj"/>"#),
    );
    assert!(m.contains(r#"link "tip""#) && m.contains("missing.obj"), "{m}");
    let m = urdf_error("<robot name=\"x\"><link name=");
    assert!(m.contains("cannot read URDF"), "{m}");
}

#[test]
fn an_unreadable_urdf_file_is_named() {
    let err = load_urdf(Path::new("/nonexistent/hand.urdf")).unwrap_err();
    assert!(err.to_string().contains("/nonexistent/hand.urdf"), "{err}");
}

#[test]
fn mesh_links_become_convex_hulls() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("meshes")).unwrap();
    // A unit cube, scaled to 2 cm by the URDF.
    let cube = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
                f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";
    std::fs::write(dir.path().join("meshes/cube.obj"), cube).unwrap();
    let urdf = MINI.replace(
        r#"<capsule radius="0.01" length="0.03"/>"#,
        r#"<mesh filename="package://meshes/cube.obj" scale="0.02 0.02 0.02"/>"#,
    );
    let path = dir.path().join("hand.urdf");
    std::fs::write(&path, urdf).unwrap();
    let model = load_urdf(&path).unwrap();
    let Primitive::ConvexHull { points } = &model.links[1].collision[0] else { panic!("mesh → hull") };
    assert_eq!(points.len(), 8);
    let sdf = HandSdf::new(&model).unwrap();
    let kin = Kinematics::<f32>::new(&model);
    let mut poses = vec![Isometry3::identity(); 2];
    kin.forward(&Isometry3::identity(), &[0.0], &mut poses).unwrap();
    let mut d = [0.0; 2];
    sdf.distances(&poses, &[Point3::new(0.01, 0.01, 0.01), Point3::new(0.05, 0.01, 0.01)], &mut d, None)
        .unwrap();
    assert!((d[0] + 0.01).abs() < 1e-6 && (d[1] - 0.03).abs() < 1e-6, "{d:?}");
    let err = TensorHand::new(&model, &Device::Cpu, DType::F32).unwrap_err();
    assert!(matches!(err, HandError::Unsupported(_)), "{err}");
}

#[test]
fn points_file_errors_name_the_link() {
    let model = HandModel::shadow_hand();
    let text = r#"{"fingertips": [{"name": "ff", "link": "ffdistl", "pos": [0, 0, 0.026]}], "contact_candidates": [], "keypoints": []}"#;
    let err = HandPoints::parse(text, Path::new("my.points.json"), &model).unwrap_err().to_string();
    assert!(err.contains("my.points.json") && err.contains("ffdistl"), "{err}");
}
