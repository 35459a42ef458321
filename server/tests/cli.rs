//! The `omomo` binary's command line: help, and failures that name the
//! problem instead of panicking.

use std::process::Command;

fn omomo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_omomo"))
}

#[test]
fn help_lists_the_subcommands() {
    let output = omomo().arg("--help").output().expect("run omomo --help");
    assert!(output.status.success());
    let help = String::from_utf8_lossy(&output.stdout);
    assert!(help.contains("inspect"), "{help}");
}

#[test]
fn a_missing_capture_is_reported_by_path() {
    let output = omomo()
        .args(["inspect", "/definitely/not/here/odometry.csv"])
        .output()
        .expect("run omomo inspect");
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("/definitely/not/here/odometry.csv"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn an_unknown_format_override_is_refused_with_the_name() {
    let output = omomo()
        .args(["inspect", "Cargo.toml", "--format", "betamax"])
        .output()
        .expect("run omomo inspect");
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("betamax"), "{stderr}");
}

/// The oldest Stray layout (7 columns) in GL camera axes: `inspect` names
/// the convention it detected, and `--camera-axes` forces the other one.
#[test]
fn inspect_reports_and_overrides_the_camera_axes() {
    let log = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../capture-format/tests/fixtures/poselog/stray7_gl/export/odometry.csv"
    );
    let output = omomo()
        .args(["inspect", log])
        .output()
        .expect("run omomo inspect");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}");
    assert!(
        stdout.contains("read as GL (ARKit) camera axes"),
        "{stdout}"
    );
    let output = omomo()
        .args(["inspect", log, "--camera-axes", "cv"])
        .output()
        .expect("run omomo inspect");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}");
    assert!(stdout.contains("(caller override)"), "{stdout}");
    let output = omomo()
        .args(["inspect", log, "--camera-axes", "sideways"])
        .output()
        .expect("run omomo inspect");
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("sideways"));
    // With a mesh the flag reaches the parser through the capture options.
    let mesh = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../capture-format/tests/fixtures/object_frame/box_yup.obj"
    );
    let output = omomo()
        .args(["inspect", log, "--mesh", mesh, "--camera-axes", "cv"])
        .output()
        .expect("run omomo inspect");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}");
    assert!(stdout.contains("(caller override)"), "{stdout}");
    assert!(stdout.contains("mesh: box_yup.obj"), "{stdout}");
}
