//! `omomo synth` end to end through the built binary: a real ARKit capture
//! and a mesh in, every output format out, each checked by an independent
//! reader (glTF-Validator, our BVH reader against the JSON, numpy for the
//! npz); same seed same motion; and the offline training loop
//! (`omomo data` → `omomo train` ×2 → `omomo eval` → `omomo synth --model`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use e2e_tests::{omomo_binary, shared_data, write_box_obj};
use serde_json::Value;

const CAPTURE: &str = "arkit-samples/arkit-data-logger/ARKit_camera_pose_LARR_letters.txt";

fn out_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("synth-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create test dir");
    dir
}

fn omomo(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(omomo_binary())
        .args(args)
        .output()
        .expect("run omomo")
}

fn ok(output: Output, what: &str) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(output.status.success(), "{what} failed:\n{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

fn synth(capture: &Path, mesh: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args: Vec<&std::ffi::OsStr> = vec![
        "synth".as_ref(),
        capture.as_os_str(),
        "--mesh".as_ref(),
        mesh.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ];
    args.extend(extra.iter().map(|a| std::ffi::OsStr::new(*a)));
    ok(omomo(&args), "omomo synth")
}

fn strict() -> bool {
    std::env::var_os("OMOMO_SHARED_DATA").is_some()
}

fn tools_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools")
}

/// Khronos glTF-Validator on `file`: 0 errors, 0 warnings.
fn assert_gltf_valid(file: &Path) {
    if !tools_dir().join("node_modules/gltf-validator").exists() {
        assert!(
            !strict(),
            "tools/node_modules is missing: run `npm ci --prefix tools`"
        );
        eprintln!("skipping glTF-Validator (npm ci --prefix tools)");
        return;
    }
    let output = Command::new("node")
        .arg(tools_dir().join("validate_gltf.mjs"))
        .arg(file)
        .output()
        .expect("node on PATH");
    let report: Value = serde_json::from_slice(&output.stdout).expect("validator JSON report");
    assert_eq!(report["errors"], 0, "{report}");
    assert_eq!(report["warnings"], 0, "{report}");
}

fn joint_positions(motion: &Value) -> Vec<[f32; 3]> {
    let flat: Vec<f32> = motion["channels"]["joint_positions"]
        .as_array()
        .expect("joint_positions")
        .iter()
        .flat_map(|v| match v {
            Value::Array(xyz) => xyz.iter().map(|c| c.as_f64().unwrap() as f32).collect(),
            n => vec![n.as_f64().unwrap() as f32],
        })
        .collect();
    flat.chunks(3).map(|c| [c[0], c[1], c[2]]).collect()
}

#[test]
fn synth_writes_every_format_from_a_real_capture() {
    let Some(capture) = shared_data(CAPTURE) else {
        return;
    };
    let dir = out_dir("formats");
    let mesh = dir.join("box.obj");
    write_box_obj(&mesh, [0.4, 0.3, 0.3]);
    let steps = ["--steps", "4", "--seed", "7"];

    let json_path = dir.join("motion.json");
    let log = synth(&capture, &mesh, &json_path, &steps);
    assert!(log.contains("NO RIG OFFSET GIVEN"), "{log}");
    assert!(
        log.contains("100%"),
        "the progress bar reaches 100 %: {log}"
    );
    let motion: Value = serde_json::from_slice(&std::fs::read(&json_path).unwrap()).unwrap();
    assert_eq!(motion["format"], "omomo-motion");
    assert_eq!(motion["model_id"], "omomo-default-v3");
    assert_eq!(motion["options"]["seed"], 7);
    assert_eq!(motion["options"]["steps"], 4);
    // The capture is 27.5 s: 826 frames at 30 fps, nine 120-frame windows.
    let frames = motion["frame_count"].as_u64().unwrap() as usize;
    assert_eq!(frames, 826);
    assert_eq!(motion["options"]["windows"], 9);
    let joints = joint_positions(&motion);
    assert_eq!(joints.len(), frames * 24);
    assert!(joints.iter().flatten().all(|c| c.is_finite()));
    for hand in ["contact_left", "contact_right"] {
        assert_eq!(motion["channels"][hand].as_array().unwrap().len(), frames);
    }
    // The object track rides along (flat xyz per frame).
    assert_eq!(
        motion["object"]["translations"].as_array().unwrap().len(),
        frames * 3
    );

    // BVH: our reader gives back the JSON's joint positions within 1 mm.
    let bvh_path = dir.join("motion.bvh");
    synth(&capture, &mesh, &bvh_path, &steps);
    let bvh = motion_format::read_bvh(&std::fs::read(&bvh_path).unwrap()).unwrap();
    assert!((bvh.fps() - 30.0).abs() < 1e-3);
    let index: Vec<usize> = (0..24)
        .map(|j| match j {
            22 => bvh.joint_index("left_wrist_end").unwrap(),
            23 => bvh.joint_index("right_wrist_end").unwrap(),
            _ => bvh.joint_index(motion_format::JOINT_NAMES[j]).unwrap(),
        })
        .collect();
    let mut worst = 0f32;
    for frame in (0..frames).step_by(25) {
        // The BVH is y up, metres; the JSON z up, metres.
        let world = bvh.world_positions(frame).unwrap();
        for (j, &k) in index.iter().enumerate() {
            let p = motion_format::rotation::y_up_to_z_up(world[k]);
            let q = glam::Vec3::from_array(joints[frame * 24 + j]);
            worst = worst.max(p.distance(q));
        }
    }
    assert!(worst < 1e-3, "BVH joints are {worst} m from the JSON's");

    // GLB: validator-clean.
    let glb_path = dir.join("motion.glb");
    synth(&capture, &mesh, &glb_path, &steps);
    let glb = std::fs::read(&glb_path).unwrap();
    assert_eq!(&glb[..4], b"glTF");
    assert_gltf_valid(&glb_path);

    // npz: numpy reads it and it agrees with the JSON.
    let npz_path = dir.join("motion.npz");
    synth(&capture, &mesh, &npz_path, &steps);
    check_npz(&npz_path, &json_path, frames);
}

fn check_npz(npz: &Path, json: &Path, frames: usize) {
    let python = std::env::var("OMOMO_PYTHON").unwrap_or_else(|_| "python3".to_owned());
    let has_numpy = Command::new(&python)
        .args(["-c", "import numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_numpy {
        assert!(!strict(), "{python} cannot import numpy");
        eprintln!("skipping the numpy check of the npz");
        return;
    }
    let output = Command::new(&python)
        .arg(tools_dir().join("check_npz.py"))
        .arg(npz)
        .args([
            "--frames",
            &frames.to_string(),
            "--fps",
            "30",
            "--motion-json",
        ])
        .arg(json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "check_npz failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

#[test]
fn the_same_seed_gives_the_same_motion_and_another_seed_another() {
    let Some(capture) = shared_data(CAPTURE) else {
        return;
    };
    let dir = out_dir("seeds");
    let mesh = dir.join("box.obj");
    write_box_obj(&mesh, [0.4, 0.3, 0.3]);
    let run = |name: &str, seed: &str| {
        let path = dir.join(name);
        synth(
            &capture,
            &mesh,
            &path,
            &["--steps", "2", "--seed", seed, "--samples", "2"],
        );
        let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
        [0, 1].map(|k| std::fs::read(dir.join(format!("{stem}.sample{k}.json"))).unwrap())
    };
    let a = run("a.json", "3");
    let b = run("b.json", "3");
    let c = run("c.json", "4");
    assert_eq!(a, b, "same seed, same bytes");
    assert_ne!(a[0], a[1], "two samples of one request differ");
    assert_ne!(a[0], c[0], "another seed, another motion");
}

#[test]
fn bad_synth_requests_fail_with_a_clear_message() {
    let dir = out_dir("bad");
    let mesh = dir.join("box.obj");
    write_box_obj(&mesh, [0.4, 0.3, 0.3]);
    let log = dir.join("poses.csv");
    std::fs::write(&log, "timestamp, frame, x, y, z, qx, qy, qz, qw\n").unwrap();
    let cases: [(&str, &[&str], &str); 4] = [
        ("out.fbx", &[], "cannot tell the output format"),
        ("out.json", &["--sampler", "euler"], "unknown sampler"),
        ("out.json", &["--contact", "glue"], "unknown contact mode"),
        (
            "out.json",
            &["--samples", "0"],
            "samples must be at least 1",
        ),
    ];
    let capture = shared_data(CAPTURE).unwrap_or_else(|| log.clone());
    for (file, extra, message) in cases {
        let out = dir.join(file);
        let mut args: Vec<&std::ffi::OsStr> = vec![
            "synth".as_ref(),
            capture.as_os_str(),
            "--mesh".as_ref(),
            mesh.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
        ];
        args.extend(extra.iter().map(|a| std::ffi::OsStr::new(*a)));
        let output = omomo(&args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{file} {extra:?} should fail");
        assert!(stderr.contains(message), "{file} {extra:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(!out.exists(), "nothing is written for a refused request");
    }
    // A pose log with a header and no rows is refused with the file named.
    let output = omomo(&[
        "synth".as_ref(),
        log.as_os_str(),
        "--mesh".as_ref(),
        mesh.as_os_str(),
        "-o".as_ref(),
        dir.join("x.json").as_os_str(),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("poses.csv"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn data_train_eval_and_synth_with_the_trained_model() {
    let Some(mocap) = shared_data("mocap") else {
        return;
    };
    let Some(capture) = shared_data(CAPTURE) else {
        return;
    };
    let dir = out_dir("train");
    let data = dir.join("data");
    let model = dir.join("model");
    ok(
        omomo(&[
            "data".as_ref(),
            "--mocap".as_ref(),
            mocap.as_os_str(),
            "--sequences".as_ref(),
            "12".as_ref(),
            "--seed".as_ref(),
            "5".as_ref(),
            "--out".as_ref(),
            data.as_os_str(),
        ]),
        "omomo data",
    );
    assert!(data.join("manifest.json").is_file());
    for (stage, steps) in [("1", "3"), ("2", "3"), ("1", "5")] {
        let output = omomo(&[
            "train".as_ref(),
            "--stage".as_ref(),
            stage.as_ref(),
            "--data".as_ref(),
            data.as_os_str(),
            "--steps".as_ref(),
            steps.as_ref(),
            "--batch".as_ref(),
            "4".as_ref(),
            "--out".as_ref(),
            model.as_os_str(),
            "--id".as_ref(),
            "tiny-test".as_ref(),
        ]);
        let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
        ok(output, "omomo train");
        assert!(
            stdout.contains(&format!("stage {stage} trained to step {steps}")),
            "{stdout}"
        );
    }
    // The second stage-1 run resumed from step 3 rather than starting over.
    let state: Value =
        serde_json::from_slice(&std::fs::read(model.join("stage1-checkpoint/state.json")).unwrap())
            .unwrap();
    assert_eq!(state["step"], 5, "{state}");
    let json = dir.join("eval.json");
    let output = omomo(&[
        "eval".as_ref(),
        "--model".as_ref(),
        model.as_os_str(),
        "--data".as_ref(),
        data.as_os_str(),
        "--mocap".as_ref(),
        mocap.as_os_str(),
        "--splits".as_ref(),
        "unseen_object".as_ref(),
        "--samples".as_ref(),
        "2".as_ref(),
        "--max-windows".as_ref(),
        "2".as_ref(),
        "--steps".as_ref(),
        "3".as_ref(),
        "--json".as_ref(),
        json.as_os_str(),
    ]);
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    ok(output, "omomo eval");
    for row in [
        "default model",
        "w/o contact constraints",
        "reference contact mode",
        "with ground-truth hands",
        "no-learning baseline",
        "ground truth",
    ] {
        assert!(stdout.contains(&format!("| {row} |")), "{row}: {stdout}");
    }
    let report: Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(report["model"], "tiny-test");
    assert_eq!(report["unseen_object"]["windows"], 2);
    let out = dir.join("tiny.json");
    let mesh = dir.join("box.obj");
    write_box_obj(&mesh, [0.4, 0.3, 0.3]);
    synth(
        &capture,
        &mesh,
        &out,
        &["--model", model.to_str().unwrap(), "--steps", "2"],
    );
    let motion: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(motion["model_id"], "tiny-test");
}
