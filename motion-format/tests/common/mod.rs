//! Helpers shared by the integration tests: the test motion, output paths,
//! shared-data lookup and the external checkers (numpy, glTF-Validator).
#![allow(dead_code)]

pub mod glb_reader;

use std::path::{Path, PathBuf};
use std::process::Command;

use motion_format::{HumanMotion, Skeleton, synthetic};

/// True when CI asks for every external check to run (missing data or tools
/// are then failures, not skips).
pub fn strict() -> bool {
    std::env::var_os("OMOMO_SHARED_DATA").is_some()
}

/// A walking motion built by FK from known local rotations, carrying a box.
pub fn walk(frames: usize) -> HumanMotion {
    synthetic::walk_with_box(frames, 30.0, Skeleton::scaled(1.78).unwrap(), 2).unwrap()
}

/// A fresh output directory for one test.
pub fn out_dir(test: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("motion-format")
        .join(test);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A file under `shared/data`, or `None` (with a message) when it is missing
/// and the run is not strict.
pub fn shared_data(relative: &str) -> Option<PathBuf> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(relative);
    if path.exists() {
        Some(path)
    } else if strict() {
        panic!("OMOMO_SHARED_DATA is set but {} is missing", path.display());
    } else {
        eprintln!("skipping: {} is missing", path.display());
        None
    }
}

/// The Python with numpy (`OMOMO_PYTHON`, default `python3`), or `None`
/// (with a message) when it has no numpy and the run is not strict.
pub fn python_with_numpy() -> Option<String> {
    let python = std::env::var("OMOMO_PYTHON").unwrap_or_else(|_| "python3".to_owned());
    let ok = Command::new(&python)
        .args(["-c", "import numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        Some(python)
    } else if strict() {
        panic!("OMOMO_SHARED_DATA is set but {python} cannot import numpy (set OMOMO_PYTHON)");
    } else {
        eprintln!(
            "skipping: {python} cannot import numpy (set OMOMO_PYTHON to a Python with numpy)"
        );
        None
    }
}

/// The repository's `tools/` directory.
pub fn tools_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools")
}

/// Runs the Khronos glTF-Validator (tools/validate_gltf.mjs) on `files` and
/// asserts 0 errors and 0 warnings; skips when `tools/node_modules` is not
/// installed (`npm ci` in tools/) unless the run is strict.
pub fn assert_gltf_valid(files: &[PathBuf]) {
    let tools = tools_dir();
    if !tools.join("node_modules/gltf-validator").exists() {
        if strict() {
            panic!(
                "OMOMO_SHARED_DATA is set but tools/node_modules is missing: run `npm ci` in tools/"
            );
        }
        eprintln!("skipping glTF-Validator: run `npm ci` in tools/ to install it");
        return;
    }
    let output = Command::new("node")
        .arg(tools.join("validate_gltf.mjs"))
        .args(files)
        .output()
        .expect("node must be on PATH when tools/node_modules is installed");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let mut reports = 0;
    for line in stdout.lines() {
        let report: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(report["errors"], 0, "{line}");
        assert_eq!(report["warnings"], 0, "{line}");
        reports += 1;
    }
    assert_eq!(
        reports,
        files.len(),
        "stdout: {stdout}\nstderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(output.status.success());
}
