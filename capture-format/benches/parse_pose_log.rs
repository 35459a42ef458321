//! Parse time of a 10-minute, 60 Hz pose log (36 000 rows) per format:
//! generates the logs in memory, parses each N times (detection, cleaning
//! and all) and prints the median and fastest wall time and the median
//! on-CPU time of the parsing thread (robust on a shared machine).
//! Target: < 50 ms.
//!
//! Run: `cargo bench -p capture-format --bench parse_pose_log [-- FORMAT]`.

use std::fmt::Write as _;
use std::hint::black_box;
use std::time::{Duration, Instant};

use capture_format::{InputFiles, ZipLimits, parse_pose_log};
use glam::{DMat3, DQuat, DVec3};

const ROWS: usize = 36_000;
const RATE_HZ: f64 = 60.0;
const RUNS: usize = 15;
const TARGET: Duration = Duration::from_millis(50);

/// A smooth handheld trajectory: (uptime s, GL camera-to-world rotation,
/// position).
fn trajectory() -> Vec<(f64, DQuat, DVec3)> {
    (0..ROWS)
        .map(|i| {
            let s = i as f64 / RATE_HZ;
            let q = DQuat::from_euler(
                glam::EulerRot::YXZ,
                0.3 * s.sin() + 0.01 * s,
                -0.25 + 0.05 * (0.7 * s).sin(),
                0.04 * (2.1 * s).sin(),
            );
            let p = DVec3::new(
                (0.2 * s).sin(),
                0.05 * (1.1 * s).sin(),
                1.0 - (0.2 * s).cos(),
            );
            (65_575.597_600_791 + s, q, p)
        })
        .collect()
}

fn stray_15_columns(traj: &[(f64, DQuat, DVec3)]) -> String {
    let mut out = String::from(
        "timestamp, frame, x, y, z, qx, qy, qz, qw, fx, fy, cx, cy, distortion_center_x, distortion_center_y\n",
    );
    for (i, (t, q, p)) in traj.iter().enumerate() {
        let cv = *q * DQuat::from_xyzw(1.0, 0.0, 0.0, 0.0);
        let _ = writeln!(
            out,
            "{t:.9}, {i:06}, {:.8}, {:.8}, {:.8}, {:.8}, {:.8}, {:.8}, {:.8}, 1597.8881, 1597.8881, 955.3694, 717.7071, , ",
            p.x, p.y, p.z, cv.x, cv.y, cv.z, cv.w
        );
    }
    out
}

fn arkit_data_logger(traj: &[(f64, DQuat, DVec3)]) -> String {
    let mut out = String::from("# Created at 2024-01-01 00:00:00 benchmark \n");
    for (t, q, p) in traj {
        let m = DMat3::from_quat(*q);
        let r = |row: usize, col: usize| m.col(col)[row];
        let _ = writeln!(
            out,
            "{:.0} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} ",
            t * 1e9,
            r(0, 0),
            r(0, 1),
            r(0, 2),
            p.x,
            r(1, 0),
            r(1, 1),
            r(1, 2),
            p.y,
            r(2, 0),
            r(2, 1),
            r(2, 2),
            p.z
        );
    }
    out
}

fn ios_logger(traj: &[(f64, DQuat, DVec3)]) -> String {
    let mut out = String::new();
    for (t, q, p) in traj {
        let _ = write!(
            out,
            "{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}\r\n",
            t + 1.6e9,
            p.x,
            p.y,
            p.z,
            q.w,
            q.x,
            q.y,
            q.z
        );
    }
    out
}

fn native_json(traj: &[(f64, DQuat, DVec3)]) -> String {
    let frames: Vec<String> = traj
        .iter()
        .map(|(t, q, p)| {
            format!(
                r#"{{"timestamp":{t:.9},"position":[{:.8},{:.8},{:.8}],"orientation":[{:.8},{:.8},{:.8},{:.8}]}}"#,
                p.x, p.y, p.z, q.x, q.y, q.z, q.w
            )
        })
        .collect();
    format!(
        r#"{{"format":"omomo-pose-log","version":1,"kind":"camera","time_unit":"s","frames":[{}]}}"#,
        frames.join(",")
    )
}

/// On-CPU time of this thread (Linux `schedstat`, ns), so that the numbers
/// stay meaningful on a machine shared with other jobs.
fn thread_cpu() -> Option<Duration> {
    let stat = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns = stat.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

fn main() {
    let traj = trajectory();
    let logs = [
        (
            "stray-scanner (15 col)",
            "odometry.csv",
            stray_15_columns(&traj),
        ),
        (
            "arkit-data-logger",
            "ARKit_camera_pose.txt",
            arkit_data_logger(&traj),
        ),
        ("ios-logger", "ARposes.txt", ios_logger(&traj)),
        ("native (JSON)", "log.json", native_json(&traj)),
    ];
    println!(
        "parse_pose_log: {ROWS} rows ({} min at {RATE_HZ} Hz), {RUNS} runs each",
        ROWS as f64 / RATE_HZ / 60.0
    );
    println!(
        "| format | bytes | frames | median wall ms | min wall ms | median CPU ms | < {} ms (CPU) |",
        TARGET.as_millis()
    );
    println!("|---|---:|---:|---:|---:|---:|---|");
    // `cargo bench --bench parse_pose_log -- stray` runs matching formats only.
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    for (label, name, text) in logs {
        if !filter.is_empty() && !filter.iter().any(|f| label.contains(f.as_str())) {
            continue;
        }
        let bytes = text.into_bytes();
        let mut times = Vec::with_capacity(RUNS);
        let mut cpu = Vec::with_capacity(RUNS);
        let mut frames = 0;
        for _ in 0..RUNS {
            let upload = bytes.clone();
            let cpu_start = thread_cpu();
            let start = Instant::now();
            let input = InputFiles::from_bytes(name, upload, &ZipLimits::default())
                .expect("in-memory input");
            let parsed = parse_pose_log(black_box(&input), None).expect("generated log parses");
            times.push(start.elapsed());
            if let (Some(a), Some(b)) = (cpu_start, thread_cpu()) {
                cpu.push(b - a);
            }
            frames = black_box(parsed).frames_kept;
        }
        times.sort();
        cpu.sort();
        let median = times[RUNS / 2];
        let cpu_median = cpu.get(cpu.len() / 2).copied();
        let judged = cpu_median.unwrap_or(median);
        println!(
            "| {label} | {} | {frames} | {:.2} | {:.2} | {} | {} |",
            bytes.len(),
            median.as_secs_f64() * 1e3,
            times[0].as_secs_f64() * 1e3,
            cpu_median.map_or("n/a".to_string(), |d| format!(
                "{:.2}",
                d.as_secs_f64() * 1e3
            )),
            if judged < TARGET { "ok" } else { "MISSED" }
        );
    }
}
