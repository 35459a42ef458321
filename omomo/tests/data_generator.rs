//! The procedural interaction generator: determinism, physical sanity of the
//! person and the object, and contact labels that match the geometry.
//!
//! The mocap-driven tests read `shared/data/mocap` in place; they skip
//! quietly when it is missing unless `OMOMO_SHARED_DATA` is set.

mod mocap_support;
use mocap_support::mocap_dir;

use std::sync::OnceLock;

use glam::{Quat, Vec3};
use motion_format::{HumanMotion, JOINT_NAMES, Skeleton};
use omomo::data::generate::{GeneratorConfig, body};
use omomo::data::mocap::{SourceMotion, retarget};
use omomo::data::pcg::Pcg32;
use omomo::data::{Generator, ObjectKind, SequenceSpec, Verb};

fn generator() -> Option<&'static Generator> {
    static GEN: OnceLock<Option<Generator>> = OnceLock::new();
    GEN.get_or_init(|| mocap_dir().map(|d| Generator::from_mocap_dir(&d).expect("mocap loads")))
        .as_ref()
}

fn object_vertices(m: &HumanMotion, t: usize) -> Vec<Vec3> {
    let o = m.object.as_ref().expect("sequence has an object");
    o.vertices
        .iter()
        .map(|v| o.rotations[t] * *v + o.translations[t])
        .collect()
}

fn nearest(points: &[Vec3], p: Vec3) -> f32 {
    points
        .iter()
        .map(|v| v.distance(p))
        .fold(f32::INFINITY, f32::min)
}

#[test]
fn the_same_spec_gives_the_same_sequence() {
    let Some(g) = generator() else { return };
    let spec = SequenceSpec {
        seed: 99,
        kind: ObjectKind::LargeBox,
        verb: Verb::LiftCarry,
        height_m: 1.8,
    };
    let a = g.sequence(spec).unwrap().expect("feasible");
    let b = g.sequence(spec).unwrap().expect("feasible");
    assert_eq!(a, b);
    let c = g
        .sequence(SequenceSpec { seed: 100, ..spec })
        .unwrap()
        .expect("feasible");
    assert_ne!(a.motion.joint_positions, c.motion.joint_positions);
}

#[test]
fn every_verb_yields_plausible_people_and_objects() {
    let Some(g) = generator() else { return };
    let kinds = [
        ObjectKind::SmallBox,
        ObjectKind::Chair,
        ObjectKind::Table,
        ObjectKind::Suitcase,
        ObjectKind::Lamp,
    ];
    let mut made = 0;
    for (i, verb) in Verb::ALL.into_iter().enumerate() {
        for (k, kind) in kinds.into_iter().enumerate() {
            let spec = SequenceSpec {
                seed: (i * 10 + k) as u64,
                kind,
                verb,
                height_m: 1.6 + 0.05 * k as f32,
            };
            let Some(seq) = g.sequence(spec).unwrap() else {
                continue;
            };
            made += 1;
            let m = &seq.motion;
            let n = m.frame_count();
            assert!(n >= 120, "{spec:?}: only {n} frames, less than one window");
            assert_eq!(seq.track.frame_count(), n);
            assert_eq!(m.fps, 30.0);
            // Bones keep their lengths (positions come from FK).
            let lengths = m.skeleton.bone_lengths();
            for t in (0..n).step_by(17) {
                for (j, length) in lengths.iter().enumerate().skip(1) {
                    let p = motion_format::PARENTS[j] as usize;
                    let l = m.joint_positions[t][j].distance(m.joint_positions[t][p]);
                    assert!((l - length).abs() < 1e-3, "{spec:?} bone {j} frame {t}");
                }
            }
            let mut contact_frames = 0;
            for t in 0..n {
                let verts = object_vertices(m, t);
                // The object never sinks into the floor.
                let low = verts.iter().map(|v| v.z).fold(f32::INFINITY, f32::min);
                assert!(low > -0.01, "{spec:?} object at z {low} in frame {t}");
                // Labelled contacts are real: the palm is at the mesh.
                for (s, on) in [(22, m.contacts[t].left), (23, m.contacts[t].right)] {
                    if on {
                        contact_frames += 1;
                        let d = nearest(&verts, m.joint_positions[t][s]);
                        assert!(
                            d < 0.05,
                            "{spec:?} frame {t}: palm {s} is {d} m from the object"
                        );
                    }
                }
                // The body stays above the floor (toes may graze it).
                let lowest = m.joint_positions[t]
                    .iter()
                    .map(|p| p.z)
                    .fold(f32::INFINITY, f32::min);
                assert!(lowest > -0.06, "{spec:?} frame {t}: joint at z {lowest}");
                // Pelvis stays at a human height.
                let pelvis = m.joint_positions[t][0].z;
                assert!(
                    (0.4..1.3).contains(&pelvis),
                    "{spec:?} frame {t}: pelvis at {pelvis}"
                );
            }
            // Contact is intermittent: there is touching and not touching.
            assert!(
                contact_frames > 15,
                "{spec:?}: {contact_frames} contact frames"
            );
            assert!(
                m.contacts.iter().any(|c| !c.left && !c.right),
                "{spec:?}: never released"
            );
        }
    }
    assert!(made >= 20, "only {made} feasible sequences");
}

#[test]
fn planted_feet_do_not_slide_while_standing_at_the_object() {
    let Some(g) = generator() else { return };
    let spec = SequenceSpec {
        seed: 5,
        kind: ObjectKind::SmallBox,
        verb: Verb::TiltRotate,
        height_m: 1.7,
    };
    let seq = g.sequence(spec).unwrap().expect("feasible");
    let m = &seq.motion;
    // While both hands hold the object the person stands: ankles fixed.
    let held: Vec<usize> = (0..m.frame_count())
        .filter(|&t| m.contacts[t].left && m.contacts[t].right)
        .collect();
    assert!(held.len() > 30);
    for w in held.windows(2).filter(|w| w[1] == w[0] + 1) {
        for ankle in [7, 8] {
            let d = m.joint_positions[w[1]][ankle].distance(m.joint_positions[w[0]][ankle]);
            assert!(
                d < 0.01,
                "ankle {ankle} moved {d} m between frames {} and {}",
                w[0],
                w[1]
            );
        }
    }
}

#[test]
fn datasets_cover_the_requested_kinds_and_bodies() {
    let Some(g) = generator() else { return };
    let cfg = GeneratorConfig {
        sequences: 12,
        seed: 3,
        kinds: vec![ObjectKind::TrashCan, ObjectKind::Monitor, ObjectKind::Mop],
        height_range: (1.55, 1.95),
        augment_sequences: 0,
    };
    let seqs = g.dataset(&cfg).unwrap();
    assert!(seqs.len() >= 10);
    for kind in &cfg.kinds {
        assert!(seqs.iter().any(|s| s.spec.kind == *kind));
    }
    let heights: Vec<f32> = seqs.iter().map(|s| s.spec.height_m).collect();
    assert!(heights.iter().all(|h| (1.55..1.95).contains(h)));
    assert!(
        heights.iter().cloned().fold(0.0, f32::max) - heights.iter().cloned().fold(9.0, f32::min)
            > 0.1
    );
    assert!(
        g.dataset(&GeneratorConfig {
            kinds: vec![],
            ..cfg
        })
        .is_err()
    );
}

#[test]
fn augmentation_shapes_come_after_the_dataset_and_only_train() {
    let Some(g) = generator() else { return };
    let cfg = GeneratorConfig {
        sequences: 4,
        seed: 5,
        kinds: vec![ObjectKind::Chair, ObjectKind::TrashCan],
        height_range: (1.6, 1.8),
        augment_sequences: 0,
    };
    let plain = g.dataset(&cfg).unwrap();
    let augmented = g
        .dataset(&GeneratorConfig {
            augment_sequences: 6,
            ..cfg.clone()
        })
        .unwrap();
    // The first sequences are the plain dataset, unchanged.
    assert_eq!(plain.len(), 4);
    for (a, b) in plain.iter().zip(&augmented) {
        assert_eq!(a.spec, b.spec);
        assert_eq!(a.motion, b.motion);
    }
    let extra = &augmented[plain.len()..];
    assert!(
        extra.len() >= 5,
        "only {} augmentation draws were feasible",
        extra.len()
    );
    let splits = omomo::data::SplitConfig::default();
    for s in extra {
        assert_eq!(s.spec.kind, ObjectKind::Assembly);
        assert_eq!(
            splits.split_of(s.spec.seed, s.spec.kind),
            omomo::data::Split::Train
        );
        // The person really moves it: some frames hold it.
        assert!(s.motion.contacts.iter().any(|c| c.left || c.right));
    }
    // Random shapes: no two draws alike.
    let heights: Vec<f32> = extra.iter().map(|s| s.object.height).collect();
    assert!(
        heights.windows(2).all(|w| (w[0] - w[1]).abs() > 1e-4),
        "{heights:?}"
    );
}

#[test]
fn bodies_vary_but_stand_on_the_floor() {
    let mut rng = Pcg32::new(1, 2);
    for h in [1.55, 1.7, 1.95] {
        let sk = body(h, &mut rng).unwrap();
        let rest = sk.rest_positions();
        let feet = rest[10].z.min(rest[11].z);
        assert!((feet - 0.02 * h / 1.7).abs() < 1e-4, "feet at {feet}");
        let crown = rest[15].z + 0.145 * h / 1.7;
        assert!((crown - h).abs() < 0.06 * h, "crown {crown} for {h}");
    }
    assert!(body(f32::NAN, &mut rng).is_err());
}

/// CMU MotionBuilder names for the joints24 joints we retarget from.
fn cmu_name(j: usize) -> &'static str {
    match JOINT_NAMES[j] {
        "pelvis" => "Hips",
        "left_hip" => "LeftUpLeg",
        "right_hip" => "RightUpLeg",
        "left_knee" => "LeftLeg",
        "right_knee" => "RightLeg",
        "left_ankle" => "LeftFoot",
        "right_ankle" => "RightFoot",
        "left_foot" => "LeftToeBase",
        "right_foot" => "RightToeBase",
        "spine3" => "Spine1",
        "neck" => "Neck",
        "head" => "Head",
        "left_collar" => "LeftShoulder",
        "right_collar" => "RightShoulder",
        "left_shoulder" => "LeftArm",
        "right_shoulder" => "RightArm",
        "left_elbow" => "LeftForeArm",
        "right_elbow" => "RightForeArm",
        "left_wrist" => "LeftHand",
        "right_wrist" => "RightHand",
        "left_palm" => "LeftFingerBase",
        "right_palm" => "RightFingerBase",
        other => other,
    }
}

#[test]
fn retargeting_our_own_skeleton_reproduces_limb_directions() {
    // A known motion on the default body, renamed to CMU joint names.
    let body = Skeleton::default_body();
    let frames = 90;
    let mut source = SourceMotion {
        name: "synthetic".into(),
        fps: 30.0,
        joint_names: (0..24).map(|j| cmu_name(j).to_string()).collect(),
        frames: Vec::new(),
    };
    let mut expected = Vec::new();
    for t in 0..frames {
        let s = (t as f32 * 0.2).sin();
        let mut local = [Quat::IDENTITY; 22];
        local[0] = Quat::from_rotation_z(0.3);
        local[1] = Quat::from_rotation_x(-0.4 * s);
        local[2] = Quat::from_rotation_x(0.4 * s);
        local[4] = Quat::from_rotation_x(0.3 + 0.3 * s);
        local[5] = Quat::from_rotation_x(0.3 - 0.3 * s);
        local[16] = Quat::from_rotation_y(1.2) * Quat::from_rotation_x(0.3 * s);
        local[17] = Quat::from_rotation_y(-1.2);
        local[18] = Quat::from_rotation_z(-0.5);
        let root = Vec3::new(0.02 * t as f32, 0.0, 0.93);
        let (pos, _) = body.fk(root, &local);
        source.frames.push(pos.to_vec());
        expected.push(pos);
    }
    let clips = retarget(&source, &body).unwrap();
    assert_eq!(clips.len(), 1);
    let clip = &clips[0];
    assert!(clip.frames.len() >= frames - 2);
    // Re-pose the retargeted frames on the same body (heading restored) and
    // compare limb directions.
    let yaw = 0.3 - std::f32::consts::FRAC_PI_2;
    let h = omomo::data::kin::heading(yaw);
    for (t, f) in clip.frames.iter().enumerate().step_by(7) {
        let global = f.local.map(|q| h * q);
        let pos = body.positions_from_global(expected[t][0], &global);
        for (a, b) in [(1, 4), (4, 7), (16, 18), (18, 20), (7, 10), (20, 22)] {
            let got = (pos[b] - pos[a]).normalize();
            let want = (expected[t][b] - expected[t][a]).normalize();
            assert!(
                got.dot(want) > 0.999,
                "frame {t} bone {a}->{b}: {got} vs {want}"
            );
        }
    }
    // Walking at 0.6 m/s along +x with the body turned by 0.3 rad.
    let v =
        clip.frames[45].velocity * (body.rest_offsets[4].length() + body.rest_offsets[7].length());
    assert!((v.length() - 0.6).abs() < 0.05, "speed {v}");
}
