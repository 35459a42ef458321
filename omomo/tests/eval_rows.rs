//! `run_eval` end to end on generated test data: the ground-truth row scores
//! zero error and full contact agreement, the no-learning baseline is worse
//! but finite, and the table names every row.

mod mocap_support;
use mocap_support::mocap_dir;

use omomo::data::generate::GeneratorConfig;
use omomo::data::store::save_dataset;
use omomo::data::{Generator, ObjectKind, Split, SplitConfig};
use omomo::eval::{Baseline, GroundTruth, Method, run_eval};

#[test]
fn ground_truth_scores_zero_and_the_baseline_does_not() {
    let Some(mocap) = mocap_dir() else { return };
    let generator = Generator::from_mocap_dir(&mocap).unwrap();
    let seqs = generator
        .dataset(&GeneratorConfig {
            sequences: 3,
            seed: 21,
            kinds: vec![ObjectKind::Suitcase, ObjectKind::Lamp],
            height_range: (1.6, 1.8),
            augment_sequences: 0,
        })
        .unwrap();
    let dir = std::env::temp_dir().join(format!("omomo-eval-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    save_dataset(
        &dir,
        &seqs,
        &SplitConfig::default(),
        serde_json::Value::Null,
    )
    .unwrap();

    let mut gt = GroundTruth;
    let mut base = Baseline {
        db: generator.database(),
    };
    let mut methods: Vec<&mut dyn Method> = vec![&mut gt, &mut base];
    let report = run_eval(&dir, Split::UnseenObject, &mut methods, 2, Some(6)).unwrap();
    assert_eq!(report.windows, 6);
    let (g, b) = (&report.rows[0], &report.rows[1]);
    assert_eq!(g.samples, 1, "deterministic rows run once");
    assert!(
        g.failures.is_empty() && b.failures.is_empty(),
        "{:?} {:?}",
        g.failures,
        b.failures
    );
    assert!(
        g.best.hand_jpe_mm < 1e-3
            && g.best.mpjpe_mm < 1e-3
            && g.best.t_root_mm < 1e-3
            && g.best.o_root < 1e-4
    );
    assert!(g.best.contact_recall > 0.5, "{:?}", g.best);
    assert!(b.best.mpjpe_mm > 1.0 && b.best.t_root_mm > 10.0);
    for v in [
        b.best.hand_jpe_mm,
        b.best.foot_sliding,
        b.best.collision_percent,
        b.best.contact_f1,
    ] {
        assert!(v.is_finite());
    }
    // MPVPE on the body mesh: zero for the truth itself, not for the
    // baseline.
    let (gv, bv) = (g.best.mpvpe_mm, b.best.mpvpe_mm);
    assert!(gv.is_some_and(|v| v < 1e-3), "{gv:?}");
    assert!(bv.is_some_and(|v| v > 1.0 && v.is_finite()), "{bv:?}");
    let table = report.table();
    assert!(table.contains("ground truth") && table.contains("no-learning baseline"));
    let json = serde_json::to_value(&report).unwrap();
    assert_eq!(json["rows"].as_array().map(|r| r.len()), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}
