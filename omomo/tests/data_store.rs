//! Dataset folders: what is saved loads back (to the file format's rounding),
//! with splits, kinds and verbs; bad manifests are rejected with context.

mod mocap_support;
use mocap_support::mocap_dir;

use std::path::PathBuf;

use omomo::data::generate::GeneratorConfig;
use omomo::data::store::{load_dataset, save_dataset};
use omomo::data::{DataError, Generator, ObjectKind, Split, SplitConfig};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("omomo-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn a_saved_dataset_loads_back_with_its_splits() {
    let Some(mocap) = mocap_dir() else { return };
    let generator = Generator::from_mocap_dir(&mocap).unwrap();
    let config = GeneratorConfig {
        sequences: 6,
        seed: 11,
        kinds: vec![ObjectKind::Chair, ObjectKind::Suitcase],
        height_range: (1.6, 1.8),
        augment_sequences: 0,
    };
    let sequences = generator.dataset(&config).unwrap();
    let dir = scratch("store");
    let splits = SplitConfig::default();
    save_dataset(&dir, &sequences, &splits, serde_json::json!({"test": true})).unwrap();

    let all = load_dataset(&dir, &[]).unwrap();
    assert_eq!(all.len(), sequences.len());
    for (stored, original) in all.iter().zip(&sequences) {
        assert_eq!(stored.seed, original.spec.seed);
        assert_eq!(stored.kind, original.spec.kind);
        assert_eq!(stored.verb, original.spec.verb);
        assert_eq!(
            stored.split,
            splits.split_of(original.spec.seed, original.spec.kind)
        );
        assert_eq!(stored.motion.frame_count(), original.motion.frame_count());
        assert_eq!(stored.motion.contacts, original.motion.contacts);
        assert_eq!(stored.mesh.faces, original.mesh.faces);
        for (a, b) in stored
            .motion
            .joint_positions
            .iter()
            .zip(&original.motion.joint_positions)
        {
            for (p, q) in a.iter().zip(b) {
                // The motion file stores 0.1 mm.
                assert!(p.distance(*q) < 2e-4);
            }
        }
        let pose = stored.track.segments[0].poses[7];
        let orig = original.track.segments[0].poses[7];
        assert!((pose.translation - orig.translation).length() < 2e-4);
    }
    // Suitcases are held out: they only appear in the unseen-object split.
    let unseen = load_dataset(&dir, &[Split::UnseenObject]).unwrap();
    assert!(!unseen.is_empty());
    assert!(unseen.iter().all(|s| s.kind == ObjectKind::Suitcase));
    let train = load_dataset(&dir, &[Split::Train]).unwrap();
    assert!(train.iter().all(|s| s.kind == ObjectKind::Chair));

    // A manifest of another format is refused, naming the file.
    std::fs::write(
        dir.join("manifest.json"),
        r#"{"format":"other","version":1,"provenance":null,"sequences":[]}"#,
    )
    .unwrap();
    match load_dataset(&dir, &[]) {
        Err(DataError::Schema { path, found, .. }) => {
            assert!(path.ends_with("manifest.json"));
            assert!(found.contains("other"));
        }
        other => panic!("expected a schema error, got {other:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(matches!(load_dataset(&dir, &[]), Err(DataError::Io { .. })));
}
