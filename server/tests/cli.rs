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
