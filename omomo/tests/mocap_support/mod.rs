//! The shared mocap clips the data generator needs, found next to the
//! repository (`../shared/data/mocap`).

use std::path::PathBuf;

/// The mocap folder, or `None` (the test skips) when it is absent; with
/// `OMOMO_SHARED_DATA` set (CI) a missing folder fails the test instead.
pub fn mocap_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/data/mocap"
    ));
    if dir.join("cmu_bvh/131_01.bvh").exists() {
        Some(dir)
    } else if std::env::var_os("OMOMO_SHARED_DATA").is_some() {
        panic!("OMOMO_SHARED_DATA is set but {} is missing", dir.display());
    } else {
        None
    }
}
