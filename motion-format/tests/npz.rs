//! The AMASS-style npz: its archive layout read back in Rust, and numpy's
//! view of it via `tools/check_npz.py` (which also recomputes the pose
//! parameters from the motion JSON independently).

mod common;

use std::io::Read;
use std::process::Command;

use motion_format::{write_json, write_npz};

#[test]
fn npz_entries_are_stored_npy_files() {
    let motion = common::walk(12);
    let mut bytes = Vec::new();
    write_npz(&motion, &mut bytes).unwrap();
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(bytes)).unwrap();
    let mut names: Vec<String> = archive.file_names().map(str::to_owned).collect();
    names.sort();
    let expected = [
        "betas",
        "gender",
        "mocap_frame_rate",
        "mocap_time_length",
        "num_betas",
        "pose_body",
        "pose_eye",
        "pose_hand",
        "pose_jaw",
        "poses",
        "root_orient",
        "surface_model_type",
        "trans",
    ];
    assert_eq!(names, expected.map(|k| format!("{k}.npy")));
    let mut entry = archive.by_name("poses.npy").unwrap();
    assert_eq!(entry.compression(), zip::CompressionMethod::Stored);
    let mut data = Vec::new();
    entry.read_to_end(&mut data).unwrap();
    assert_eq!(&data[..8], b"\x93NUMPY\x01\x00");
    let header_len = u16::from_le_bytes([data[8], data[9]]) as usize;
    let header = std::str::from_utf8(&data[10..10 + header_len]).unwrap();
    assert!(header.contains("'shape': (12, 165)"), "{header}");
    assert_eq!(data.len(), 10 + header_len + 12 * 165 * 8);
    // Frame 0's root orientation is the first three doubles.
    let root: Vec<f64> = data[10 + header_len..10 + header_len + 24]
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
        .collect();
    let expected = motion_format::rotation::quat_to_axis_angle(
        motion.local_rotations[0][0] * motion_format::rotation::SMPL_TO_INTERNAL,
    );
    for (a, b) in root.iter().zip(expected.to_array()) {
        assert!((a - f64::from(b)).abs() < 1e-6);
    }
}

#[test]
fn numpy_loads_the_npz_and_agrees_with_the_motion() {
    let Some(python) = common::python_with_numpy() else {
        return;
    };
    let dir = common::out_dir("npz");
    let motion = common::walk(60);
    let npz = dir.join("walk.npz");
    let json = dir.join("walk.json");
    write_npz(&motion, &mut std::fs::File::create(&npz).unwrap()).unwrap();
    write_json(&motion, &mut std::fs::File::create(&json).unwrap()).unwrap();
    let output = Command::new(python)
        .arg(common::tools_dir().join("check_npz.py"))
        .arg(&npz)
        .args(["--frames", "60", "--fps", "30", "--motion-json"])
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "check_npz failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        stdout.contains("13 keys ok") && stdout.contains("matches"),
        "{stdout}"
    );
}
