//! The training loop on a tiny network: the loss falls, validation runs on
//! the EMA weights, checkpoints resume where they stopped, and configs that
//! do not fit the stage are refused.

use burn::prelude::*;
use motion_format::Skeleton;
use motion_format::synthetic::walk_with_box;
use omomo::bps::BpsBasis;
use omomo::canon::CanonHeading;
use omomo::denoiser::DenoiserConfig;
use omomo::train::samples::{CanonWindow, TrainSequence, canonical_windows, joint_stats};
use omomo::train::{Stage, TrainConfig, TrainData, TrainError, train_stage};

fn tiny(stage: Stage) -> DenoiserConfig {
    let base = match stage {
        Stage::Palms => DenoiserConfig::reference_stage1(),
        Stage::Body => DenoiserConfig::reference_stage2(),
    };
    base.with_d_model(32)
        .with_n_layers(1)
        .with_n_heads(2)
        .with_d_k(16)
        .with_d_v(16)
        .with_d_ffn(32)
}

fn sequences() -> Vec<TrainSequence> {
    (0..3)
        .map(|k| {
            let m = walk_with_box(
                150 + 20 * k,
                30.0,
                Skeleton::scaled(1.6 + 0.1 * k as f32).unwrap(),
                4,
            )
            .unwrap();
            TrainSequence::from_motion(&m).expect("the synthetic walk carries a box")
        })
        .collect()
}

/// The stage-2 windows of [`sequences`] under `heading`, and training data
/// with the last two as validation.
fn body_data(heading: CanonHeading) -> (Vec<CanonWindow>, TrainData) {
    let windows = canonical_windows(&sequences(), &BpsBasis::reference(), false, heading).unwrap();
    let stats = joint_stats(&windows).unwrap();
    let data = TrainData::new(Stage::Body, &windows[..7], &windows[7..], stats).unwrap();
    (windows, data)
}

/// An empty scratch folder for this test process.
fn scratch_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("omomo-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn config(stage: Stage, steps: usize) -> TrainConfig {
    let mut cfg = TrainConfig::reference(stage, tiny(stage));
    cfg.batch_size = 4;
    cfg.steps = steps;
    cfg.learning_rate = 2e-3;
    cfg.log_every = 5;
    cfg.val_every = 10;
    cfg.checkpoint_every = 0;
    cfg.seed = 7;
    cfg
}

#[test]
fn stage2_loss_falls_and_a_checkpoint_resumes() {
    let seqs = sequences();
    let basis = BpsBasis::reference();
    let (windows, data) = body_data(CanonHeading::Travel);
    assert_eq!(windows.len(), 3 + 3 + 3); // 150, 170, 190 frames at stride 60
    let device = Device::flex();
    let dir = scratch_dir("train-test");

    let mut cfg = config(Stage::Body, 30);
    cfg.checkpoint_dir = Some(dir.clone());
    let mut reports = Vec::new();
    let first = train_stage(&cfg, &data, &device, &mut |p| reports.push(*p)).unwrap();
    assert_eq!(first.steps_done, 30);
    let h = &first.history;
    assert!(h.len() >= 6);
    assert!(
        h.last().unwrap().1 < 0.8 * h[0].1,
        "loss did not fall: {h:?}"
    );
    assert!(first.val_loss.is_some_and(|v| v.is_finite()));
    assert!(reports.iter().any(|p| p.val_loss.is_some()));
    assert!(reports.iter().all(|p| p.steps_per_s > 0.0 || p.step == 0));
    assert!(dir.join("state.json").is_file() && dir.join("online.bpk").is_file());

    // Resume: ten more steps on top of the thirty.
    cfg.steps = 40;
    let second = train_stage(&cfg, &data, &device, &mut |_| {}).unwrap();
    assert_eq!(second.steps_done, 40);
    assert_eq!(&second.history[..first.history.len()], &first.history[..]);
    assert!(second.history.last().unwrap().1 < 0.8 * h[0].1);
    // A checkpoint of another stage is refused.
    let other = TrainData::new(
        Stage::Palms,
        &canonical_windows(&seqs, &basis, true, CanonHeading::Travel).unwrap(),
        &[],
        joint_stats(&windows).unwrap(),
    )
    .unwrap();
    let mut palms = config(Stage::Palms, 5);
    palms.checkpoint_dir = Some(dir.clone());
    assert!(matches!(
        train_stage(&palms, &other, &device, &mut |_| {}),
        Err(TrainError::Checkpoint { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stage1_trains_on_bps_and_mismatched_configs_are_refused() {
    let seqs = sequences();
    let basis = BpsBasis::reference();
    let windows = canonical_windows(&seqs, &basis, true, CanonHeading::Travel).unwrap();
    let stats = joint_stats(&windows).unwrap();
    let data = TrainData::new(Stage::Palms, &windows, &[], stats.clone()).unwrap();
    let device = Device::flex();
    let out = train_stage(&config(Stage::Palms, 20), &data, &device, &mut |_| {}).unwrap();
    assert_eq!(out.steps_done, 20);
    assert!(out.history.iter().all(|h| h.1.is_finite()));
    // Stage-2 network on stage-1 data.
    let mut wrong = config(Stage::Palms, 5);
    wrong.model = tiny(Stage::Body);
    assert!(matches!(
        train_stage(&wrong, &data, &device, &mut |_| {}),
        Err(TrainError::Config { .. })
    ));
    // Stage-1 data without BPS.
    let no_bps = canonical_windows(&seqs, &basis, false, CanonHeading::Travel).unwrap();
    assert!(TrainData::new(Stage::Palms, &no_bps, &[], stats).is_err());
}

#[test]
fn a_run_started_from_saved_weights_fine_tunes_them() {
    let seqs = sequences();
    let basis = BpsBasis::reference();
    let (_, data) = body_data(CanonHeading::ObjectAxes);
    let device = Device::flex();
    let dir = scratch_dir("finetune-test");

    let mut cfg = config(Stage::Body, 40);
    cfg.checkpoint_dir = Some(dir.clone());
    let trained = train_stage(&cfg, &data, &device, &mut |_| {}).unwrap();
    let weights = dir.join("ema.safetensors");
    assert!(weights.is_file());

    // Same seed, same batches: only the starting weights differ.
    let fresh = train_stage(&config(Stage::Body, 5), &data, &device, &mut |_| {}).unwrap();
    let mut tune = config(Stage::Body, 5);
    tune.init_weights = Some(weights.clone());
    let tuned = train_stage(&tune, &data, &device, &mut |_| {}).unwrap();
    let (fresh_start, tuned_start) = (fresh.history[0].1, tuned.history[0].1);
    let trained_end = trained.history.last().unwrap().1;
    assert!(
        tuned_start < 0.8 * fresh_start,
        "fine-tuning started at loss {tuned_start}, a fresh run at {fresh_start}"
    );
    assert!(
        tuned_start < 1.5 * trained_end,
        "fine-tuning started at {tuned_start}, the trained run ended at {trained_end}"
    );
    // The step count starts again at 0 (no checkpoint was resumed).
    assert_eq!(tuned.steps_done, 5);

    // Weights of the other stage's network, or no file, are refused.
    let palms_windows = canonical_windows(&seqs, &basis, true, CanonHeading::ObjectAxes).unwrap();
    let palms_data = TrainData::new(
        Stage::Palms,
        &palms_windows,
        &[],
        joint_stats(&palms_windows).unwrap(),
    )
    .unwrap();
    let mut wrong = config(Stage::Palms, 5);
    wrong.init_weights = Some(weights);
    assert!(matches!(
        train_stage(&wrong, &palms_data, &device, &mut |_| {}),
        Err(TrainError::Checkpoint { .. })
    ));
    let mut missing = config(Stage::Body, 5);
    missing.init_weights = Some(dir.join("nothing.safetensors"));
    assert!(matches!(
        train_stage(&missing, &data, &device, &mut |_| {}),
        Err(TrainError::Checkpoint { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}
