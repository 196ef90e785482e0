//! The patched rapier's exact solve of a joint tree (`IntegrationParameters::joint_tree_solver`,
//! `vendor/rapier3d/PATCHES.md`), on plain rapier worlds: a chain of light links carrying a load
//! far heavier than they are, the case where Gauss–Seidel lets the hand's fingers come apart.
//! The same chain with the switch off is the control that must fail. (The hand under a squeeze,
//! limits included, is tested in `sim.rs`.)

use rapier3d::prelude::*;

const LINKS: usize = 5;
const LINK_MASS: f32 = 0.005;
const LINK_LENGTH: f32 = 0.02;
const LOAD_MASS: f32 = 1.0;
/// Each joint may turn this far either way (rad).
const LIMIT: f32 = 0.05;

/// How far a world's joints have come apart and gone past their limits, worst over a run.
#[derive(Debug, Default)]
struct Worst {
    separation: f32,
    limit_excess: f32,
}

/// The solver settings the tabletop uses (6 substeps × 1 PGS sweep + 1 stabilisation sweep),
/// with or without the tree solve and speculative limits.
fn world(tree: bool) -> PhysicsWorld {
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::new(0.0, 0.0, -9.81);
    world.integration_parameters = IntegrationParameters {
        num_solver_iterations: 6,
        num_internal_pgs_iterations: 1,
        num_internal_stabilization_iterations: 1,
        joint_tree_solver: tree,
        ..IntegrationParameters::default()
    };
    world
}

/// A cantilever: a fixed base, `LINKS` links of 5 g along +x joined by revolute joints about y
/// limited to ±`LIMIT`, and a 1 kg ball welded to the tip. Gravity bends every joint onto its
/// limit and pulls the chain apart. Returns the joints in base-to-tip order.
fn cantilever(world: &mut PhysicsWorld) -> Vec<ImpulseJointHandle> {
    let base = world.bodies.insert(RigidBodyBuilder::fixed());
    let mut parent = base;
    let mut joints = Vec::new();
    for i in 0..LINKS {
        let x = (i as f32 + 0.5) * LINK_LENGTH;
        let link = world
            .bodies
            .insert(RigidBodyBuilder::dynamic().translation(Vector::new(x, 0.0, 0.0)).can_sleep(false));
        let collider = ColliderBuilder::cuboid(LINK_LENGTH / 2.0, 0.004, 0.004).mass(LINK_MASS);
        world.colliders.insert_with_parent(collider, link, &mut world.bodies);
        let anchor1 = if i == 0 { Vector::ZERO } else { Vector::new(LINK_LENGTH / 2.0, 0.0, 0.0) };
        let joint = RevoluteJointBuilder::new(Vector::Y)
            .local_anchor1(anchor1)
            .local_anchor2(Vector::new(-LINK_LENGTH / 2.0, 0.0, 0.0))
            .limits([-LIMIT, LIMIT])
            .contacts_enabled(false);
        joints.push(world.impulse_joints.insert(parent, link, joint, true));
        parent = link;
    }
    let tip = (LINKS as f32 + 1.0) * LINK_LENGTH;
    let load = world
        .bodies
        .insert(RigidBodyBuilder::dynamic().translation(Vector::new(tip, 0.0, 0.0)).can_sleep(false));
    world.colliders.insert_with_parent(ColliderBuilder::ball(0.02).mass(LOAD_MASS), load, &mut world.bodies);
    let weld = FixedJointBuilder::new()
        .local_anchor1(Vector::new(LINK_LENGTH / 2.0, 0.0, 0.0))
        .local_anchor2(Vector::new(-LINK_LENGTH / 2.0, 0.0, 0.0))
        .contacts_enabled(false);
    world.impulse_joints.insert(parent, load, weld, true);
    joints
}

/// Distance between a joint's two anchors, and how far its angle about y is past its limit.
fn violation(world: &PhysicsWorld, handle: ImpulseJointHandle) -> (f32, f32) {
    let joint = world.impulse_joints.get(handle).unwrap();
    let (b1, b2) = (&world.bodies[joint.body1()], &world.bodies[joint.body2()]);
    let frame1 = *b1.position() * joint.data.local_frame1;
    let frame2 = *b2.position() * joint.data.local_frame2;
    let separation = (frame1.translation - frame2.translation).length();
    let relative = frame1.rotation.inverse() * frame2.rotation;
    let (axis, angle) = relative.to_axis_angle();
    let about_x = angle * axis.x.signum();
    (separation, (about_x.abs() - LIMIT).max(0.0))
}

/// The first second: the straight chain falls onto its limits, the load whipping the light links
/// both ways faster than a substep's reach. The figures count from when it hangs.
const FALL_STEPS: usize = 60;

fn run(tree: bool, steps: usize) -> (Worst, PhysicsWorld) {
    let mut world = world(tree);
    let joints = cantilever(&mut world);
    let mut worst = Worst::default();
    for step in 0..steps {
        world.step();
        if step < FALL_STEPS {
            continue;
        }
        for &j in &joints {
            let (separation, excess) = violation(&world, j);
            worst.separation = worst.separation.max(separation);
            worst.limit_excess = worst.limit_excess.max(excess);
        }
    }
    (worst, world)
}

#[test]
fn the_tree_solve_holds_a_loaded_chain_together() {
    // Ten seconds hanging: 200 times the links' mass pulling them apart and onto their limits.
    let (pgs, _) = run(false, 600);
    let (tree, _) = run(true, 600);
    // The control: Gauss–Seidel alone lets the chain come apart by centimetres.
    assert!(pgs.separation > 0.01, "the control no longer fails, so this test shows nothing: {pgs:?}");
    assert!(tree.separation < 1e-3, "joints came {} m apart", tree.separation);
    // Under this load the limits still chatter (up to ~0.15 rad past, against ~2.4 rad for the
    // control): the limit rows' active set is not yet stable with a load 200× the links' mass.
    assert!(tree.limit_excess < pgs.limit_excess / 4.0, "limits: tree {tree:?}, control {pgs:?}");
}

#[test]
fn the_tree_solve_gives_bit_identical_runs() {
    let (_, a) = run(true, 120);
    let (_, b) = run(true, 120);
    for ((_, ra), (_, rb)) in a.bodies.iter().zip(b.bodies.iter()) {
        let (pa, pb) = (ra.position(), rb.position());
        assert_eq!(pa.translation.to_array().map(f32::to_bits), pb.translation.to_array().map(f32::to_bits));
        assert_eq!(pa.rotation.to_array().map(f32::to_bits), pb.rotation.to_array().map(f32::to_bits));
    }
}

#[test]
fn a_loop_of_joints_is_left_to_gauss_seidel_and_still_steps() {
    // A four-bar loop under gravity: one of its joints cannot join the tree.
    let mut world = world(true);
    let base = world.bodies.insert(RigidBodyBuilder::fixed());
    let corners = [Vector::new(0.0, 0.0, -0.05), Vector::new(0.05, 0.0, -0.05), Vector::new(0.05, 0.0, 0.0)];
    let mut bodies = vec![base];
    for c in corners {
        let body = world.bodies.insert(RigidBodyBuilder::dynamic().translation(c).can_sleep(false));
        world.colliders.insert_with_parent(ColliderBuilder::ball(0.005).mass(0.01), body, &mut world.bodies);
        bodies.push(body);
    }
    let positions = [Vector::ZERO, corners[0], corners[1], corners[2]];
    for i in 0..4 {
        let (a, b) = (bodies[i], bodies[(i + 1) % 4]);
        let (pa, pb) = (positions[i], positions[(i + 1) % 4]);
        let joint = SphericalJointBuilder::new()
            .local_anchor1((pb - pa) / 2.0)
            .local_anchor2((pa - pb) / 2.0)
            .contacts_enabled(false);
        world.impulse_joints.insert(a, b, joint, true);
    }
    for _ in 0..300 {
        world.step();
    }
    for (_, body) in world.bodies.iter() {
        let p = body.position().translation;
        assert!(p.is_finite() && p.length() < 0.2, "a loop body went to {p:?}");
    }
}
