//! The whole pipeline with the shipped default model on a long procedural
//! capture (several overlapping windows): one motion per sample covering
//! every frame, joint positions consistent with the rotations, contact
//! labels per frame, and no seam: at every window boundary the largest
//! joint step stays within the clip's own frame-to-frame motion (at most 1.25 × its
//! 99th-percentile step away from the seams; unsmoothed seams jumped ~7×).

mod mocap_support;
use mocap_support::mocap_dir;

use std::path::Path;
use std::sync::atomic::AtomicBool;

use burn::prelude::Device;
use motion_format::HumanMotion;
use omomo::bundle::ModelBundle;
use omomo::data::generate::GeneratorConfig;
use omomo::data::{Generator, InteractionSequence, ObjectKind};
use omomo::pipeline::{Progress, Stage, Stage1Pick, SynthesisOptions, synthesize};
use omomo::sampler::SamplerKind;
use omomo::windows::WindowPlan;

fn shipped_model() -> ModelBundle {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/default");
    ModelBundle::load(&dir, &Device::flex()).expect("the shipped model bundle loads")
}

/// Largest joint displacement between frames `t` and `t + 1`, metres.
fn step(joints: &[[glam::Vec3; 24]], t: usize) -> f32 {
    (0..24)
        .map(|j| joints[t + 1][j].distance(joints[t][j]))
        .fold(0.0, f32::max)
}

#[test]
fn a_long_capture_is_one_seamless_motion() {
    let Some(mocap) = mocap_dir() else { return };
    let generator = Generator::from_mocap_dir(&mocap).unwrap();
    let seqs = generator
        .dataset(&GeneratorConfig {
            sequences: 8,
            seed: 77,
            kinds: vec![ObjectKind::ALL[0]],
            height_range: (1.6, 1.8),
            augment_sequences: 0,
        })
        .unwrap();
    let seq = seqs
        .iter()
        .max_by_key(|s| s.motion.frame_count())
        .expect("sequences");
    let frames = seq.motion.frame_count();
    assert!(frames >= 300, "need several windows, got {frames} frames");
    let bundle = shipped_model();
    let plan = WindowPlan::new(frames, bundle.window_frames, bundle.overlap_frames).unwrap();
    assert!(plan.windows.len() >= 3, "{} windows", plan.windows.len());

    let options = SynthesisOptions {
        sampler: SamplerKind::Ddim { steps: 5 },
        samples: 2,
        seed: 11,
        ..SynthesisOptions::default()
    };
    let mut reports: Vec<Progress> = Vec::new();
    let cancel = AtomicBool::new(false);
    let motions = synthesize(
        &bundle,
        &Device::flex(),
        &seq.track,
        &seq.mesh,
        &options,
        &mut |p| reports.push(p),
        &cancel,
    )
    .unwrap();
    assert_eq!(motions.len(), 2);
    // Progress covers every window of both stages and ends with stitching.
    for k in 0..plan.windows.len() {
        for stage in [Stage::Stage1, Stage::Stage2] {
            assert!(
                reports
                    .iter()
                    .any(|p| p.window == k && p.stage == stage && p.step == 5 && p.steps == 5),
                "window {k} {stage:?}"
            );
        }
    }
    assert_eq!(reports.last().map(|p| p.stage), Some(Stage::Stitch));

    for motion in &motions {
        assert_eq!(motion.frame_count(), frames);
        assert_eq!(motion.contacts.len(), frames);
        // Positions are the skeleton's FK of the rotations (one body that
        // every export shows the same way).
        for t in (0..frames).step_by(37) {
            let fk = motion
                .skeleton
                .positions_from_global(motion.root_translation[t], &motion.global_rotations[t]);
            for (j, (a, b)) in fk.iter().zip(&motion.joint_positions[t]).enumerate() {
                assert!(a.distance(*b) < 1e-4, "frame {t} joint {j}");
            }
        }
        let steps: Vec<f32> = (0..frames - 1)
            .map(|t| step(&motion.joint_positions, t))
            .collect();
        let seams: Vec<usize> = (1..plan.windows.len())
            .map(|k| plan.known_range(k).end)
            .filter(|&seam| seam < frames)
            .collect();
        // The clip's own motion: every step that is not at a seam.
        let mut sorted: Vec<f32> = steps
            .iter()
            .enumerate()
            .filter(|(t, _)| !seams.contains(&(t + 1)))
            .map(|(_, s)| *s)
            .collect();
        sorted.sort_by(f32::total_cmp);
        let median = sorted[sorted.len() / 2];
        let p99 = sorted[sorted.len() * 99 / 100];
        for &seam in &seams {
            // The first frame window k samples freely follows the overlap.
            let jump = step(&motion.joint_positions, seam - 1);
            assert!(
                jump <= 1.25 * p99,
                "seam at frame {seam}: {jump:.3} m in one frame (clip median {median:.3}, p99 {p99:.3})"
            );
        }
    }
    assert_ne!(
        motions[0].joint_positions, motions[1].joint_positions,
        "two samples differ"
    );
}

#[test]
fn given_palms_replace_stage_one_and_the_arms_reach_them() {
    let Some(mocap) = mocap_dir() else { return };
    let generator = Generator::from_mocap_dir(&mocap).unwrap();
    let seq = generator
        .dataset(&GeneratorConfig {
            sequences: 1,
            seed: 5,
            kinds: vec![ObjectKind::ALL[0]],
            height_range: (1.7, 1.7),
            augment_sequences: 0,
        })
        .unwrap()
        .remove(0);
    let palms: Vec<[glam::Vec3; 2]> = seq
        .motion
        .joint_positions
        .iter()
        .map(|j| [j[22], j[23]])
        .collect();
    let bundle = shipped_model();
    let options = SynthesisOptions {
        sampler: SamplerKind::Ddim { steps: 3 },
        contact_mode: omomo::contact::ContactMode::Off,
        ..SynthesisOptions::default()
    };
    let cancel = AtomicBool::new(false);
    let motion = omomo::pipeline::synthesize_with_palms(
        &bundle,
        &Device::flex(),
        &seq.track,
        &seq.mesh,
        &options,
        &palms,
        &mut |_| {},
        &cancel,
    )
    .unwrap()
    .remove(0);
    // Where the given palm is within comfortable reach of the body's
    // shoulder, the arm IK puts the palm on it (up to the temporal
    // clean-up); where the body stage placed the body too far away, the
    // arm points at it instead.
    let rest = &motion.skeleton.rest_offsets;
    let reach = |chain: [usize; 3]| chain.iter().map(|&j| rest[j].length()).sum::<f32>();
    let arms = [
        (16usize, 22usize, reach([18, 20, 22])),
        (17, 23, reach([19, 21, 23])),
    ];
    let mut errors = Vec::new();
    for (joints, given) in motion.joint_positions.iter().zip(&palms) {
        for (side, &(shoulder, palm, length)) in arms.iter().enumerate() {
            if joints[shoulder].distance(given[side]) < 0.8 * length {
                errors.push(joints[palm].distance(given[side]));
            }
        }
    }
    assert!(errors.len() > 20, "{} reachable palm frames", errors.len());
    errors.sort_by(f32::total_cmp);
    let median = errors[errors.len() / 2];
    assert!(median < 0.03, "median reachable palm error {median} m");

    let short = &palms[..palms.len() - 1];
    let err = omomo::pipeline::synthesize_with_palms(
        &bundle,
        &Device::flex(),
        &seq.track,
        &seq.mesh,
        &options,
        short,
        &mut |_| {},
        &cancel,
    )
    .unwrap_err();
    assert!(err.to_string().contains("palm frames"), "{err}");
}

/// One box sequence of the generator, for the stage-1 candidate tests.
fn box_sequence(mocap: &Path) -> InteractionSequence {
    Generator::from_mocap_dir(mocap)
        .unwrap()
        .dataset(&GeneratorConfig {
            sequences: 1,
            seed: 9,
            kinds: vec![ObjectKind::ALL[0]],
            height_range: (1.7, 1.7),
            augment_sequences: 0,
        })
        .unwrap()
        .remove(0)
}

/// Two samples of `seq` (DDIM-3, seed 4) with `candidates` stage-1 draws
/// combined by `stage1_pick`.
fn synth_candidates(
    bundle: &ModelBundle,
    seq: &InteractionSequence,
    candidates: usize,
    stage1_pick: Stage1Pick,
) -> Vec<HumanMotion> {
    let options = SynthesisOptions {
        sampler: SamplerKind::Ddim { steps: 3 },
        samples: 2,
        seed: 4,
        stage1_candidates: candidates,
        stage1_pick,
        ..SynthesisOptions::default()
    };
    synthesize(
        bundle,
        &Device::flex(),
        &seq.track,
        &seq.mesh,
        &options,
        &mut |_| {},
        &AtomicBool::new(false),
    )
    .unwrap()
}

#[test]
fn stage_one_candidates_keep_the_palms_nearest_the_moving_object() {
    let Some(mocap) = mocap_dir() else { return };
    let seq = box_sequence(&mocap);
    let bundle = shipped_model();
    let plain = synth_candidates(&bundle, &seq, 1, Stage1Pick::HoldCost);
    let picked = synth_candidates(&bundle, &seq, 4, Stage1Pick::HoldCost);
    assert_eq!(picked.len(), 2, "one motion per sample, not per candidate");
    for m in &picked {
        assert_eq!(m.frame_count(), seq.motion.frame_count());
        assert!(m.joint_positions.iter().flatten().all(|p| p.is_finite()));
    }
    // Held frames: with four draws to choose from, each sample holds the
    // object at least as often as the plain draw (candidate 0 is that draw).
    let held = |ms: &[HumanMotion]| -> Vec<usize> {
        ms.iter()
            .map(|m| m.contacts.iter().filter(|c| c.left || c.right).count())
            .collect()
    };
    let (a, b) = (held(&plain), held(&picked));
    assert!(
        b.iter().sum::<usize>() + 10 >= a.iter().sum::<usize>(),
        "plain {a:?}, with candidates {b:?}"
    );
}

#[test]
fn averaged_candidates_give_one_motion_per_sample_with_calmer_hands() {
    let Some(mocap) = mocap_dir() else { return };
    let seq = box_sequence(&mocap);
    let bundle = shipped_model();
    let plain = synth_candidates(&bundle, &seq, 1, Stage1Pick::Mean);
    let mean = synth_candidates(&bundle, &seq, 4, Stage1Pick::Mean);
    assert_eq!(mean.len(), 2, "one motion per sample, not per candidate");
    for m in &mean {
        assert_eq!(m.frame_count(), seq.motion.frame_count());
        assert!(m.joint_positions.iter().flatten().all(|p| p.is_finite()));
    }
    assert_eq!(
        mean,
        synth_candidates(&bundle, &seq, 4, Stage1Pick::Mean),
        "same seed, same motion"
    );
    // The mean of four palm draws moves the hands less from frame to frame
    // than one draw: its sample noise has partly cancelled.
    let palm_path = |ms: &[HumanMotion]| -> f32 {
        ms.iter()
            .map(|m| {
                m.joint_positions
                    .windows(2)
                    .map(|w| w[1][22].distance(w[0][22]) + w[1][23].distance(w[0][23]))
                    .sum::<f32>()
            })
            .sum()
    };
    let (a, b) = (palm_path(&plain), palm_path(&mean));
    assert!(b < a, "palm path: one draw {a} m, mean of four {b} m");
}
