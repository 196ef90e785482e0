//! Train / test splits (UniDexGrasp §C.2): held-out categories and held-out objects of the
//! training categories, chosen deterministically from a seed.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Which part of an object set an object belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Trained on.
    Train,
    /// Held out, from a category that is trained on.
    UnseenObject,
    /// Held out with its whole category.
    UnseenCategory,
}

impl Split {
    /// Every split.
    pub const ALL: [Split; 3] = [Self::Train, Self::UnseenObject, Self::UnseenCategory];

    /// The snake_case name used in manifests and on the command line.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Train => "train",
            Self::UnseenObject => "unseen_object",
            Self::UnseenCategory => "unseen_category",
        }
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Not a split name: what was given and the names that exist.
#[derive(Debug, thiserror::Error)]
#[error("unknown split {0:?} (expected train, unseen_object or unseen_category)")]
pub struct UnknownSplit(pub String);

impl FromStr for Split {
    type Err = UnknownSplit;

    fn from_str(s: &str) -> Result<Self, UnknownSplit> {
        Self::ALL.into_iter().find(|x| x.name() == s).ok_or_else(|| UnknownSplit(s.to_owned()))
    }
}

/// How objects are divided between the splits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SplitParams {
    /// Seed of the draw. Default 0.
    pub seed: u64,
    /// Fraction of categories held out whole as `unseen_category`, rounded, and at least one
    /// when there are two categories or more. Default 0.2.
    pub unseen_category_fraction: f64,
    /// Fraction of each remaining category's objects held out as `unseen_object`, rounded,
    /// and at least one when the category has two objects or more. Default 0.25.
    pub unseen_object_fraction: f64,
}

impl Default for SplitParams {
    fn default() -> Self {
        Self { seed: 0, unseen_category_fraction: 0.2, unseen_object_fraction: 0.25 }
    }
}

/// The split of every object, given `(category, object)` pairs (repeats, such as one object
/// at several scales, are one object). A pure function of the set of pairs and `params`: the
/// order they come in does not matter, and every scale of an object lands in the same split.
///
/// Categories and, within each, objects are ranked by a seeded hash of their names and the
/// first of each ranking held out, so the counts are exact rather than left to chance.
#[must_use]
pub fn assign_splits<'a>(
    objects: impl IntoIterator<Item = (&'a str, &'a str)>,
    params: &SplitParams,
) -> BTreeMap<&'a str, Split> {
    let mut by_category: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for (category, object) in objects {
        by_category.entry(category).or_default().insert(object);
    }
    let held_out_categories =
        first_ranked(by_category.keys().copied(), params.unseen_category_fraction, params.seed, "category");
    let mut splits = BTreeMap::new();
    for (category, members) in &by_category {
        if held_out_categories.contains(category) {
            splits.extend(members.iter().map(|&o| (o, Split::UnseenCategory)));
            continue;
        }
        let held_out =
            first_ranked(members.iter().copied(), params.unseen_object_fraction, params.seed, category);
        splits.extend(
            members
                .iter()
                .map(|&o| (o, if held_out.contains(o) { Split::UnseenObject } else { Split::Train })),
        );
    }
    splits
}

/// The `round(fraction · n)` names ranked first by a hash of `(seed, salt, name)`: at least
/// one when `n ≥ 2` and `fraction > 0`, never all, so something is always left to train on.
fn first_ranked<'a>(
    names: impl Iterator<Item = &'a str>,
    fraction: f64,
    seed: u64,
    salt: &str,
) -> BTreeSet<&'a str> {
    let mut ranked: Vec<_> = names
        .map(|name| {
            let mut h = blake3::Hasher::new();
            h.update(&seed.to_le_bytes());
            h.update(salt.as_bytes());
            h.update(&[0]);
            h.update(name.as_bytes());
            (h.finalize().as_bytes().to_owned(), name)
        })
        .collect();
    ranked.sort();
    let n = ranked.len();
    let take = if fraction <= 0.0 || n < 2 {
        0
    } else {
        ((fraction.min(1.0) * n as f64).round() as usize).clamp(1, n - 1)
    };
    ranked.into_iter().take(take).map(|(_, name)| name).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_documented() {
        let p = SplitParams::default();
        assert_eq!((p.seed, p.unseen_category_fraction, p.unseen_object_fraction), (0, 0.2, 0.25));
    }

    #[test]
    fn names_parse() {
        for s in Split::ALL {
            assert_eq!(s.name().parse::<Split>().unwrap(), s);
        }
        assert!("test".parse::<Split>().is_err());
    }

    #[test]
    fn counts_are_exact_and_never_all() {
        let names = ["a", "b", "c", "d", "e", "f", "g", "h", "i", "j"];
        assert_eq!(first_ranked(names.into_iter(), 0.2, 3, "x").len(), 2);
        assert_eq!(first_ranked(names[..2].iter().copied(), 0.9, 3, "x").len(), 1);
        assert_eq!(first_ranked(names[..1].iter().copied(), 0.5, 3, "x").len(), 0);
    }
}
