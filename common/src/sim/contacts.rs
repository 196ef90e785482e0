//! Who may touch whom: rapier collision groups for the table, the object and the hand.
//!
//! Hand–hand contacts are filtered out except where fingers really meet: the last two links
//! of one finger (its "tip") against the tip of another finger, thumb included. Everything
//! else on the hand overlaps its neighbours by design (the knuckle capsules start inside the
//! palm box) and would only cost contact tests and push the joints apart.

use crate::hand::HandModel;
use rapier3d::prelude::{Group, InteractionGroups, InteractionTestMode};

const TABLE: u32 = 1 << 0;
const OBJECT: u32 = 1 << 1;
const HAND: u32 = 1 << 2;
/// The first of the per-finger tip bits; finger `c` (the `c`-th child subtree of the palm)
/// gets bit `FIRST_TIP + c`, the last bit shared by any fingers beyond.
const FIRST_TIP: u32 = 3;
const TIPS: u32 = u32::MAX << FIRST_TIP;

fn groups(memberships: u32, filter: u32) -> InteractionGroups {
    InteractionGroups::new(
        Group::from_bits_retain(memberships),
        Group::from_bits_retain(filter),
        InteractionTestMode::And,
    )
}

/// The table top touches the object and the hand.
pub(crate) fn table() -> InteractionGroups {
    groups(TABLE, OBJECT | HAND)
}

/// The object touches everything.
pub(crate) fn object() -> InteractionGroups {
    groups(OBJECT, u32::MAX)
}

/// One collision group per hand link, indexed like [`HandModel::links`].
pub(crate) fn hand_links(model: &HandModel) -> Vec<InteractionGroups> {
    let n = model.links.len();
    // Height of each link's subtree (0 for a leaf); links come parents first, so a reverse
    // sweep sees every child before its parent.
    let mut height = vec![0usize; n];
    for l in (1..n).rev() {
        if let Some(p) = model.links[l].parent {
            height[p] = height[p].max(height[l] + 1);
        }
    }
    // Which child subtree of the root (which finger) each link belongs to.
    let mut finger = vec![None::<u32>; n];
    let mut fingers = 0;
    for l in 1..n {
        finger[l] = match model.links[l].parent {
            Some(0) => {
                fingers += 1;
                Some(fingers - 1)
            }
            Some(p) => finger[p],
            None => None,
        };
    }
    (0..n)
        .map(|l| match finger[l] {
            Some(c) if height[l] <= 1 => {
                let bit = 1 << (FIRST_TIP + c).min(31);
                groups(HAND | bit, TABLE | OBJECT | (TIPS & !bit))
            }
            _ => groups(HAND, TABLE | OBJECT),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_tips_of_different_fingers_touch() {
        let model = HandModel::shadow_hand();
        let g = hand_links(&model);
        let of = |name: &str| g[model.link_index(name).unwrap()];
        assert!(of("thdistal").test(of("ffdistal")));
        assert!(of("thmiddle").test(of("mfmiddle")));
        assert!(of("ffdistal").test(of("mfdistal")));
        assert!(!of("ffdistal").test(of("ffmiddle")));
        assert!(!of("ffproximal").test(of("palm")));
        assert!(!of("thproximal").test(of("palm")));
        assert!(!of("thproximal").test(of("ffdistal")));
        assert!(g.iter().all(|l| l.test(object()) && l.test(table())));
        assert!(table().test(object()));
    }
}
