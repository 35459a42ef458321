//! Mesh loading speed and peak memory on a 250k-triangle mesh (the size of
//! Apple Object Capture's "full" detail level), in OBJ, binary PLY and GLB.
//! Target: OBJ under 1 s. Run with `cargo bench -p capture-format --bench load_mesh`.
//!
//! Each format runs in a fresh child process that reads the file it is
//! given, so freed memory from another format cannot hide allocations. Peak
//! memory is the child's VmHWM from /proc/self/status (Linux) during its
//! first load, minus its resident size just before: roughly what the loader
//! allocates. The table also gives the child's absolute peak.

use std::fmt::Write as _;
use std::time::Instant;

use capture_format::mesh::{MeshOptions, load_mesh};

/// Quads per side: 2 · 354² = 250,632 triangles.
const GRID: usize = 354;
const RUNS: usize = 5;

/// A wavy 1 m × 1 m sheet (y up), so the bounds are plausible in metres.
fn grid() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let n = GRID + 1;
    let mut vertices = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            let (x, z) = (i as f32 / GRID as f32 - 0.5, j as f32 / GRID as f32 - 0.5);
            vertices.push([x, 0.05 * (8.0 * x).sin() * (8.0 * z).cos() + 0.1, z]);
        }
    }
    let mut faces = Vec::with_capacity(2 * GRID * GRID);
    for i in 0..GRID {
        for j in 0..GRID {
            let a = (i * n + j) as u32;
            let (b, c, d) = (a + 1, a + n as u32, a + n as u32 + 1);
            faces.push([a, b, d]);
            faces.push([a, d, c]);
        }
    }
    (vertices, faces)
}

fn obj(v: &[[f32; 3]], f: &[[u32; 3]]) -> Vec<u8> {
    let mut s = String::with_capacity(v.len() * 32 + f.len() * 24);
    for p in v {
        let _ = writeln!(s, "v {:.6} {:.6} {:.6}", p[0], p[1], p[2]);
    }
    for t in f {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s.into_bytes()
}

fn ply(v: &[[f32; 3]], f: &[[u32; 3]]) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        v.len(),
        f.len()
    )
    .into_bytes();
    for p in v {
        p.iter()
            .for_each(|c| out.extend_from_slice(&c.to_le_bytes()));
    }
    for t in f {
        out.push(3);
        t.iter()
            .for_each(|i| out.extend_from_slice(&i.to_le_bytes()));
    }
    out
}

fn glb(v: &[[f32; 3]], f: &[[u32; 3]]) -> Vec<u8> {
    let mut bin = Vec::new();
    f.iter()
        .flatten()
        .for_each(|i| bin.extend_from_slice(&i.to_le_bytes()));
    let index_bytes = bin.len();
    v.iter()
        .flatten()
        .for_each(|c| bin.extend_from_slice(&c.to_le_bytes()));
    let json = serde_json::json!({
        "asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 1}, "indices": 0}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5125, "count": f.len() * 3, "type": "SCALAR"},
            {"bufferView": 1, "componentType": 5126, "count": v.len(), "type": "VEC3"}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": index_bytes},
            {"buffer": 0, "byteOffset": index_bytes, "byteLength": v.len() * 12}],
        "buffers": [{"byteLength": bin.len()}]
    });
    let mut js = serde_json::to_vec(&json).unwrap_or_default();
    while !js.len().is_multiple_of(4) {
        js.push(b' ');
    }
    let total = (12 + 8 + js.len() + 8 + bin.len()) as u32;
    let mut out = b"glTF".to_vec();
    for word in [2, total, js.len() as u32, 0x4E4F_534A] {
        out.extend_from_slice(&word.to_le_bytes());
    }
    out.extend_from_slice(&js);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(&0x004E_4942u32.to_le_bytes());
    out.extend_from_slice(&bin);
    out
}

/// A field of /proc/self/status in MiB (0 when unavailable).
fn status_mib(field: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(field))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(0.0, |kib| kib / 1024.0)
}

fn child(format: &str, path: &str) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    // Resetting the high-water mark needs Linux; elsewhere it stays cumulative.
    let _ = std::fs::write("/proc/self/clear_refs", "5");
    let rss_before = status_mib("VmRSS:");
    let mut times = Vec::new();
    let mut peak_extra = 0.0;
    for run in 0..RUNS {
        let start = Instant::now();
        let result = load_mesh(&format!("grid.{format}"), &bytes, &MeshOptions::default());
        times.push(start.elapsed().as_secs_f64() * 1e3);
        if run == 0 {
            peak_extra = status_mib("VmHWM:") - rss_before;
        }
        match result {
            Ok((mesh, _)) => assert_eq!(mesh.faces.len(), 2 * GRID * GRID),
            Err(e) => panic!("{format}: {e}"),
        }
    }
    times.sort_by(f64::total_cmp);
    println!(
        "| {format} | {:.1} | {:.1} | {:.1} | {peak_extra:.1} | {:.1} |",
        bytes.len() as f64 / (1024.0 * 1024.0),
        times[RUNS / 2],
        times[0],
        status_mib("VmHWM:")
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let [_, flag, format, path] = args.as_slice()
        && flag == "--child"
    {
        child(format, path);
        return;
    }
    let (v, f) = grid();
    let dir = std::env::temp_dir().join(format!("omomo-load-mesh-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let files = [
        ("obj", obj(&v, &f)),
        ("ply", ply(&v, &f)),
        ("glb", glb(&v, &f)),
    ];
    println!(
        "load_mesh: {} triangles, {} vertices, {RUNS} runs each, one process per format",
        f.len(),
        v.len()
    );
    println!("| format | file MiB | median ms | min ms | peak extra MiB | peak MiB |");
    println!("|---|---|---|---|---|---|");
    for (format, bytes) in &files {
        let path = dir.join(format!("grid.{format}"));
        std::fs::write(&path, bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let status = std::process::Command::new(&args[0])
            .arg("--child")
            .arg(format)
            .arg(&path)
            .status()
            .unwrap_or_else(|e| panic!("spawning the {format} child: {e}"));
        assert!(status.success(), "{format} child failed");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
