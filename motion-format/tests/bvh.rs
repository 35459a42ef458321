//! BVH: our writer read back by our general reader, and the reader on the
//! real CMU and assimp clips in `shared/data/mocap`, checked against the
//! numpy reference `tests/data/bvh_reference.json`
//! (`tools/reference/bvh_reference.py`).

mod common;

use glam::Vec3;
use motion_format::bvh::{BvhChannel, BvhWarning};
use motion_format::rotation::y_up_to_z_up;
use motion_format::{JOINT_NAMES, read_bvh, write_bvh};

#[test]
fn written_motion_reads_back_within_a_millimetre() {
    let motion = common::walk(150);
    let mut bytes = Vec::new();
    write_bvh(&motion, &mut bytes).unwrap();
    let clip = read_bvh(&bytes).unwrap();
    assert!(clip.warnings.is_empty());
    assert_eq!(clip.frames.len(), 150);
    assert!((clip.frame_time - 1.0 / 30.0).abs() < 1e-6);
    assert_eq!(clip.channel_count(), 6 + 21 * 3);
    let root = &clip.joints[0];
    assert_eq!(root.name, "pelvis");
    assert_eq!(
        root.channels,
        [
            BvhChannel::Xposition,
            BvhChannel::Yposition,
            BvhChannel::Zposition,
            BvhChannel::Zrotation,
            BvhChannel::Xrotation,
            BvhChannel::Yrotation
        ]
    );
    // Every joint by name; the palms are the wrists' End Sites.
    let index: Vec<usize> = (0..24)
        .map(|j| match j {
            22 => clip.joint_index("left_wrist_end").unwrap(),
            23 => clip.joint_index("right_wrist_end").unwrap(),
            _ => clip.joint_index(JOINT_NAMES[j]).unwrap(),
        })
        .collect();
    let mut worst = 0.0f32;
    for frame in 0..150 {
        let world = clip.world_positions(frame).unwrap();
        for (j, &k) in index.iter().enumerate() {
            let p = y_up_to_z_up(world[k]);
            worst = worst.max((p - motion.joint_positions[frame][j]).length());
        }
    }
    assert!(worst < 1e-3, "worst joint error {worst} m");
    // The file is y up: the head is above the pelvis along +y.
    let world = clip.world_positions(0).unwrap();
    assert!(world[index[15]].y > world[0].y + 0.4);
}

#[test]
fn real_clips_load_and_match_numpy_fk() {
    let reference: serde_json::Value =
        serde_json::from_str(include_str!("data/bvh_reference.json")).unwrap();
    for clip_ref in reference["clips"].as_array().unwrap() {
        let rel = clip_ref["path"].as_str().unwrap();
        let Some(path) = common::shared_data(rel) else {
            continue;
        };
        let clip = read_bvh(&std::fs::read(&path).unwrap()).unwrap();
        let names: Vec<&str> = clip.joints.iter().map(|j| j.name.as_str()).collect();
        let expected_names: Vec<&str> = clip_ref["joint_names"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap())
            .collect();
        assert_eq!(names, expected_names, "{rel}");
        assert_eq!(
            clip.channel_count() as u64,
            clip_ref["channel_count"].as_u64().unwrap()
        );
        assert_eq!(
            clip.frames.len() as u64,
            clip_ref["frame_count"].as_u64().unwrap(),
            "{rel}"
        );
        assert!(
            (f64::from(clip.frame_time) - clip_ref["frame_time"].as_f64().unwrap()).abs() < 1e-7
        );
        for frame_ref in clip_ref["frames"].as_array().unwrap() {
            let frame = frame_ref["frame"].as_u64().unwrap() as usize;
            let expected: Vec<f32> = frame_ref["positions"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap() as f32)
                .collect();
            let world = clip.world_positions(frame).unwrap();
            for (j, p) in world.iter().enumerate() {
                let e = Vec3::from_slice(&expected[j * 3..j * 3 + 3]);
                // Positions are in the clips' own units (tens to hundreds).
                assert!(
                    (*p - e).length() < 2e-3,
                    "{rel} frame {frame} joint {}: {p} vs {e}",
                    names[j]
                );
            }
        }
    }
}

#[test]
fn boxing_clip_reports_its_miscounted_frames() {
    let Some(path) = common::shared_data("mocap/assimp_bvh/Boxing_Toes.bvh") else {
        return;
    };
    let clip = read_bvh(&std::fs::read(path).unwrap()).unwrap();
    assert_eq!(
        clip.warnings,
        vec![BvhWarning::FrameCountMismatch {
            declared: 3069,
            found: 3070
        }]
    );
    assert_eq!(clip.joints.iter().filter(|j| !j.is_end_site).count(), 21);
    assert!((clip.fps() - 100.0).abs() < 1e-3);
    // ZXY rotation channels on every joint below the root.
    assert_eq!(
        clip.joints[1].channels,
        [
            BvhChannel::Zrotation,
            BvhChannel::Xrotation,
            BvhChannel::Yrotation
        ]
    );
}

#[test]
fn cmu_clip_has_a_plausible_upright_body() {
    let Some(path) = common::shared_data("mocap/cmu_bvh/01_01.bvh") else {
        return;
    };
    let clip = read_bvh(&std::fs::read(path).unwrap()).unwrap();
    assert_eq!(clip.joints.iter().filter(|j| !j.is_end_site).count(), 31);
    let world = clip.world_positions(0).unwrap();
    let head = world[clip.joint_index("Head").unwrap()];
    let toe = world[clip.joint_index("LeftToeBase").unwrap()];
    let hips = world[0];
    // Y up: head above hips above toes, in the clip's own units.
    assert!(
        head.y > hips.y && hips.y > toe.y,
        "head {head} hips {hips} toe {toe}"
    );
}
