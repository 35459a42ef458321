//! Helpers for the end-to-end tests in `tests/tests/`: locating the built
//! `omomo` binary and the shared sample data.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The `omomo` binary of this build (target/<profile>/omomo), built on demand
/// when a test is run on its own with `cargo test -p e2e-tests`.
pub fn omomo_binary() -> PathBuf {
    // The test executable lives in target/<profile>/deps/.
    let exe = std::env::current_exe().expect("test executable path");
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile> directory");
    let binary = profile_dir.join(format!("omomo{}", std::env::consts::EXE_SUFFIX));
    if !binary.exists() {
        let status = Command::new(env!("CARGO"))
            .args(["build", "-p", "server", "--bin", "omomo"])
            .status()
            .expect("run cargo build");
        assert!(status.success(), "building the omomo binary failed");
    }
    binary
}

/// A file under `../shared/data/`, or `None` when the shared data is absent
/// on this machine. With `OMOMO_SHARED_DATA` set (CI), a missing file fails
/// the test instead.
pub fn shared_data(relative: &str) -> Option<PathBuf> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(relative);
    if path.exists() {
        Some(path)
    } else if std::env::var_os("OMOMO_SHARED_DATA").is_some() {
        panic!("OMOMO_SHARED_DATA is set but {} is missing", path.display());
    } else {
        eprintln!("skipping: {} not present", path.display());
        None
    }
}

/// Writes an OBJ box of the given size (metres, y up like ARKit exports),
/// centred on the origin in x/z with its bottom at y = 0.
pub fn write_box_obj(path: &Path, size: [f32; 3]) {
    let [sx, sy, sz] = size;
    let mut obj = String::new();
    for &x in &[-sx / 2.0, sx / 2.0] {
        for &y in &[0.0, sy] {
            for &z in &[-sz / 2.0, sz / 2.0] {
                obj.push_str(&format!("v {x} {y} {z}\n"));
            }
        }
    }
    // Vertex index = 1 + 4*ix + 2*iy + iz.
    for face in [
        [1, 2, 4, 3],
        [5, 7, 8, 6],
        [1, 5, 6, 2],
        [3, 4, 8, 7],
        [1, 3, 7, 5],
        [2, 6, 8, 4],
    ] {
        obj.push_str(&format!("f {} {} {}\n", face[0], face[1], face[2]));
        obj.push_str(&format!("f {} {} {}\n", face[0], face[2], face[3]));
    }
    std::fs::write(path, obj).expect("write box obj");
}
