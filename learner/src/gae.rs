//! Generalised advantage estimation over a `[steps, envs]` rollout chunk.

use crate::LearnerError;

/// One rollout chunk's scalars, each `[steps, envs]` row-major (step-major).
///
/// The grasping task has no terminal state: every episode ends by truncation (its time limit, or
/// a physics failure), so the state it reached still has a value. `truncated[t, n]` means the
/// episode was cut after step `t`, and the recursion bootstraps from `bootstrap[t, n]`. At the
/// chunk's last step the episode usually goes on in the next chunk, so `bootstrap[steps-1, n]`
/// is read there too. Elsewhere `bootstrap` is ignored, since the next row's `values` is the
/// next state's value.
#[derive(Clone, Copy, Debug)]
pub struct Rollout<'a> {
    /// Steps per env (T).
    pub steps: usize,
    /// Environments (N).
    pub envs: usize,
    /// Reward of each step.
    pub rewards: &'a [f32],
    /// Critic value of the state each step started from.
    pub values: &'a [f32],
    /// Truncated steps.
    pub truncated: &'a [bool],
    /// Value of the state after a step where the episode is cut (see above).
    pub bootstrap: &'a [f32],
}

/// Advantages and returns (`advantage + value`), both `[steps, envs]`.
pub fn gae(r: &Rollout<'_>, gamma: f32, lambda: f32) -> Result<(Vec<f32>, Vec<f32>), LearnerError> {
    let len = r.steps * r.envs;
    for (what, got) in [
        ("rewards", r.rewards.len()),
        ("values", r.values.len()),
        ("truncated", r.truncated.len()),
        ("bootstrap", r.bootstrap.len()),
    ] {
        if got != len {
            return Err(LearnerError::shape(
                format!("rollout {what}"),
                format!("{}×{}", r.steps, r.envs),
                got,
            ));
        }
    }
    let mut adv = vec![0.0f32; len];
    for n in 0..r.envs {
        let mut next_adv = 0.0f32;
        for t in (0..r.steps).rev() {
            let i = t * r.envs + n;
            let last = t + 1 == r.steps;
            let (next_value, carry) =
                if r.truncated[i] || last { (r.bootstrap[i], 0.0) } else { (r.values[i + r.envs], next_adv) };
            let delta = r.rewards[i] + gamma * next_value - r.values[i];
            next_adv = delta + gamma * lambda * carry;
            adv[i] = next_adv;
        }
    }
    let returns = adv.iter().zip(r.values).map(|(a, v)| a + v).collect();
    Ok((adv, returns))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f32], b: &[f32]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-5, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn hand_computed_single_env() {
        // γ = 0.5, λ = 0.5 so the arithmetic is exact by hand.
        // Steps: r = [1, 2, 3], v = [0.5, 1, 1.5], no ends, bootstrap at the last step = 2.
        // δ2 = 3 + 0.5·2 − 1.5 = 2.5;  A2 = 2.5
        // δ1 = 2 + 0.5·1.5 − 1 = 1.75; A1 = 1.75 + 0.25·2.5 = 2.375
        // δ0 = 1 + 0.5·1 − 0.5 = 1;    A0 = 1 + 0.25·2.375 = 1.59375
        let r = Rollout {
            steps: 3,
            envs: 1,
            rewards: &[1.0, 2.0, 3.0],
            values: &[0.5, 1.0, 1.5],
            truncated: &[false; 3],
            bootstrap: &[9.0, 9.0, 2.0],
        };
        let (adv, ret) = gae(&r, 0.5, 0.5).unwrap();
        close(&adv, &[1.59375, 2.375, 2.5]);
        close(&ret, &[2.09375, 3.375, 4.0]);
    }

    #[test]
    fn truncation_cuts_the_recursion() {
        // Two envs, two steps (step-major). Env 0 goes on; env 1 is truncated at t = 0 with
        // bootstrap 4.0, and t = 1 is a new episode bootstrapping from 1.0.
        let r = Rollout {
            steps: 2,
            envs: 2,
            rewards: &[1.0, 1.0, 0.0, 0.0],
            values: &[2.0, 2.0, 3.0, 3.0],
            truncated: &[false, true, false, false],
            bootstrap: &[7.0, 4.0, 1.0, 1.0],
        };
        let (adv, _) = gae(&r, 0.5, 0.5).unwrap();
        // t1 (both): δ = 0 + 0.5·1 − 3 = −2.5.
        // env 0, t0: δ = 1 + 0.5·3 − 2 = 0.5, carry 0.25·(−2.5): A = −0.125.
        // env 1, t0: truncated, δ = 1 + 0.5·4 − 2 = 1, no carry.
        close(&adv, &[-0.125, 1.0, -2.5, -2.5]);
    }

    #[test]
    fn refuses_wrong_lengths() {
        let r = Rollout {
            steps: 2,
            envs: 1,
            rewards: &[1.0],
            values: &[0.0, 0.0],
            truncated: &[false; 2],
            bootstrap: &[0.0; 2],
        };
        assert!(matches!(
            gae(&r, 0.9, 0.9),
            Err(LearnerError::Policy(unidex_common::policy::PolicyError::Shape { .. }))
        ));
    }
}
