//! BPS encoding speed: 120 frames of a 50k-vertex mesh, one k-d tree (ours)
//! against exhaustive search. Prints a table; `cargo bench -p omomo --bench bps`.
//!
//! The mesh and poses are the same formulas as `tools/bench_bps.py`, which
//! times scipy's `cKDTree` (the comparison the target is set against).

use std::time::Instant;

use glam::{Quat, Vec3};
use omomo::bps::{BpsBasis, BpsEncoder, encode_frames_brute_force};

const FRAMES: usize = bps_scene::FRAMES;
/// Frames timed for the exhaustive search (it is ~1000× slower).
const BRUTE_FORCE_FRAMES: usize = 4;
#[path = "support/bps_scene.rs"]
mod bps_scene;
#[path = "support/machine.rs"]
mod machine;
use bps_scene::{mesh, pose};

/// CPU time of this process (all threads), ms, from `/proc/self/stat`
/// (`utime + stime`, in 100 Hz ticks); `None` off Linux. On a shared machine
/// the wall time depends on the load, the CPU time much less.
fn process_cpu_ms() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are the
    // 14th and 15th fields overall, the 12th and 13th after ") ".
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks * 10.0)
}

/// Best wall time of `runs` runs, the CPU time of all runs divided by `runs`,
/// and the last output.
fn best_of<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, Option<f64>, T) {
    let mut best = f64::INFINITY;
    let mut last = None;
    let cpu_start = process_cpu_ms();
    for _ in 0..runs {
        let start = Instant::now();
        let out = f();
        best = best.min(start.elapsed().as_secs_f64() * 1e3);
        last = Some(out);
    }
    let cpu = match (cpu_start, process_cpu_ms()) {
        (Some(a), Some(b)) => Some((b - a) / runs as f64),
        _ => None,
    };
    // runs >= 1 at every call site below.
    (best, cpu, last.expect("at least one run"))
}

fn main() {
    let basis = BpsBasis::reference();
    let vertices = mesh();
    let poses: Vec<(Quat, Vec3)> = (0..FRAMES).map(pose).collect();
    let threads = rayon::current_num_threads();

    let (build_ms, build_cpu, encoder) =
        best_of(5, || BpsEncoder::new(&basis, &vertices).expect("encoder"));
    let (tree_ms, tree_cpu, features) = best_of(5, || encoder.encode(&poses).expect("encode"));
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let (tree_1t_ms, tree_1t_cpu, _) = best_of(3, || {
        single.install(|| encoder.encode(&poses).expect("encode"))
    });
    let (brute_ms, brute_cpu, brute) = best_of(1, || {
        encode_frames_brute_force(&basis, &vertices, &poses[..BRUTE_FORCE_FRAMES]).expect("brute")
    });

    // The two must agree (up to exact ties) for the timing to mean anything.
    let mut max_err = 0.0f32;
    for t in 0..BRUTE_FORCE_FRAMES {
        let a = features.frame(t).expect("frame");
        let b = brute.frame(t).expect("frame");
        for (x, y) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
            let (x, y) = (Vec3::from_slice(x), Vec3::from_slice(y));
            max_err = max_err.max((x.length() - y.length()).abs());
        }
    }

    println!(
        "BPS encoding, {} vertices, {} basis points, {FRAMES} frames, {threads} rayon threads",
        vertices.len(),
        basis.len()
    );
    println!("{}", machine::machine_line(None));
    println!(
        "| method                         | frames | wall ms | ms/frame | CPU ms (all threads) |"
    );
    println!(
        "|--------------------------------|--------|---------|----------|----------------------|"
    );
    let row = |name: &str, frames: usize, ms: f64, cpu: Option<f64>| {
        let cpu = cpu.map_or_else(|| "n/a".to_string(), |c| format!("{c:.0}"));
        println!(
            "| {name:<30} | {frames:>6} | {ms:>7.1} | {:>8.3} | {cpu:>20} |",
            ms / frames as f64
        );
    };
    row("tree build (once per mesh)", 1, build_ms, build_cpu);
    row(
        &format!("one tree, {threads} threads"),
        FRAMES,
        tree_ms,
        tree_cpu,
    );
    row("one tree, 1 thread", FRAMES, tree_1t_ms, tree_1t_cpu);
    row(
        &format!("brute force, {threads} threads"),
        BRUTE_FORCE_FRAMES,
        brute_ms,
        brute_cpu,
    );
    println!("max |distance| difference tree vs brute force: {max_err:.2e} m");
}
