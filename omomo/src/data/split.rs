//! Dataset splits: by seed (train / validation / test of seen objects) and
//! by object family (the unseen-object test of the paper, which holds out
//! whole object types).
//!
//! A sequence's split is a pure function of its seed and kind, so adding
//! sequences never moves existing ones between splits. The augmentation
//! families ([`ObjectKind::AUGMENT`]) are always training data.

use super::objects::ObjectKind;

/// Which part of the data a sequence belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Split {
    /// Training.
    Train,
    /// Validation loss during training (seen objects).
    Validation,
    /// Test on seen object families.
    Test,
    /// Test on held-out object families.
    UnseenObject,
}

impl Split {
    /// Stable lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::Test => "test",
            Split::UnseenObject => "unseen_object",
        }
    }

    /// The split with this [`Self::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        [
            Split::Train,
            Split::Validation,
            Split::Test,
            Split::UnseenObject,
        ]
        .into_iter()
        .find(|s| s.name() == name)
    }
}

/// How sequences are split.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitConfig {
    /// Object families never trained on.
    pub unseen: Vec<ObjectKind>,
    /// Fraction of seen-object sequences used for validation.
    pub validation: f32,
    /// Fraction of seen-object sequences used for testing.
    pub test: f32,
}

impl Default for SplitConfig {
    /// Suitcase, stool and lamp held out (cf. the paper's suitcase, tripod,
    /// mop, small table, white chair); 10 % validation, 10 % test.
    fn default() -> Self {
        Self {
            unseen: vec![ObjectKind::Suitcase, ObjectKind::Stool, ObjectKind::Lamp],
            validation: 0.1,
            test: 0.1,
        }
    }
}

/// SplitMix64 finaliser: a well-mixed hash of the seed.
fn mix(seed: u64) -> u64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl SplitConfig {
    /// The split of a sequence.
    pub fn split_of(&self, seed: u64, kind: ObjectKind) -> Split {
        if self.unseen.contains(&kind) {
            return Split::UnseenObject;
        }
        // Augmentation shapes are not objects anyone is scored on.
        if ObjectKind::AUGMENT.contains(&kind) {
            return Split::Train;
        }
        let u = (mix(seed) >> 11) as f64 / (1u64 << 53) as f64;
        if u < self.validation as f64 {
            Split::Validation
        } else if u < (self.validation + self.test) as f64 {
            Split::Test
        } else {
            Split::Train
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unseen_kinds_never_reach_training_and_fractions_hold() {
        let cfg = SplitConfig::default();
        let mut counts = [0_usize; 3];
        for seed in 0..10_000 {
            assert_eq!(cfg.split_of(seed, ObjectKind::Lamp), Split::UnseenObject);
            match cfg.split_of(seed, ObjectKind::LargeBox) {
                Split::Train => counts[0] += 1,
                Split::Validation => counts[1] += 1,
                Split::Test => counts[2] += 1,
                Split::UnseenObject => panic!("seen kind in the unseen split"),
            }
        }
        assert!((7_700..8_300).contains(&counts[0]), "{counts:?}");
        assert!((800..1_200).contains(&counts[1]), "{counts:?}");
        assert!((800..1_200).contains(&counts[2]), "{counts:?}");
        assert!((0..1_000).all(|seed| cfg.split_of(seed, ObjectKind::Assembly) == Split::Train));
        // Stable: the same seed always lands in the same split.
        assert_eq!(
            cfg.split_of(42, ObjectKind::Chair),
            cfg.split_of(42, ObjectKind::Chair)
        );
    }
}
