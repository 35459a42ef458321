//! `omomo import` through the built binary. The official checkpoints are
//! licensed and not here; what is checked is that anything else is refused
//! with the file and the reason named, and nothing is written.

use std::path::Path;
use std::process::Command;

use e2e_tests::omomo_binary;

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../omomo/tests/fixtures/parity")
        .join(name)
}

#[test]
fn checkpoints_of_another_size_or_missing_files_are_refused_clearly() {
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("import-refused");
    let _ = std::fs::remove_dir_all(&out);
    // The parity fixtures are tiny networks, not the release's size.
    let tiny = Command::new(omomo_binary())
        .arg("import")
        .arg("--stage1")
        .arg(fixture("stage1.pt"))
        .arg("--stage2")
        .arg(fixture("stage2.pt"))
        .arg("--stats")
        .arg(fixture("parity.json"))
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&tiny.stderr);
    assert!(!tiny.status.success());
    assert!(stderr.contains("stage1.pt"), "{stderr}");
    assert!(stderr.contains("shape"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!out.join("config.json").exists(), "no bundle is written");

    let missing = Command::new(omomo_binary())
        .args(["import", "--stage1", "/nonexistent/stage1/model.pt"])
        .args(["--stage2", "/nonexistent/stage2/model.pt"])
        .args(["--stats", "/nonexistent/stats.json", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&missing.stderr);
    assert!(!missing.status.success());
    assert!(stderr.contains("/nonexistent/stage1/model.pt"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}
