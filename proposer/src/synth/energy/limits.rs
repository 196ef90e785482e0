//! E_joints: how far the joints are beyond their limits (L1), DexGraspNet's regulariser.

use unidex_common::hand::HandModel;

/// Σ max(0, q − upper) + max(0, lower − q) over the joints; `grad`, when given, has
/// `weight·∂E_joints/∂q` added. Continuous joints (infinite limits) never count.
pub(super) fn joint_limits(
    model: &HandModel,
    joints: &[f64],
    weight: f64,
    mut grad: Option<&mut [f64]>,
) -> f64 {
    let mut energy = 0.0;
    for (j, (joint, &q)) in model.joints.iter().zip(joints).enumerate() {
        let slope = if q > joint.upper {
            energy += q - joint.upper;
            1.0
        } else if q < joint.lower {
            energy += joint.lower - q;
            -1.0
        } else {
            continue;
        };
        if let Some(g) = grad.as_deref_mut() {
            g[j] += weight * slope;
        }
    }
    energy
}
