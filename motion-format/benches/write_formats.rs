//! Writes a 10-minute, 30 fps motion (18 000 frames) carrying an object in
//! every format and prints a table of write time, size and (where we have a
//! reader) read time. Run with
//! `cargo bench -p motion-format --bench write_formats`.

use std::io::Write;
use std::time::Instant;

use motion_format::{HumanMotion, MotionError, Skeleton, synthetic};

const FRAMES: usize = 18_000;
const REPEATS: usize = 3;

type Writer = fn(&HumanMotion, &mut Vec<u8>) -> Result<(), MotionError>;
type Reader = fn(&[u8]) -> Result<(), MotionError>;

fn gzip_size(bytes: &[u8]) -> usize {
    // The zip crate's deflate backend, level 6 as gzip's default.
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .compression_level(Some(6))
        .large_file(true);
    zip.start_file("f", options).unwrap();
    zip.write_all(bytes).unwrap();
    zip.finish().unwrap().into_inner().len()
}

fn best_of<T>(mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::MAX;
    let mut last = None;
    for _ in 0..REPEATS {
        let start = Instant::now();
        let out = f();
        best = best.min(start.elapsed().as_secs_f64());
        last = Some(out);
    }
    (best, last.unwrap())
}

fn main() {
    let start = Instant::now();
    // A 16 × 16-quad-per-face box: 1 734 vertices, 3 072 triangles.
    let motion = synthetic::walk_with_box(FRAMES, 30.0, Skeleton::default_body(), 16).unwrap();
    println!(
        "motion: {} frames at {} fps ({:.0} s), object with {} vertices; built in {:.2} s",
        motion.frame_count(),
        motion.fps,
        motion.duration_s(),
        motion.object.as_ref().map_or(0, |o| o.vertices.len()),
        start.elapsed().as_secs_f64()
    );
    let formats: [(&str, Writer, Option<Reader>); 5] = [
        (
            "json",
            |m, out| motion_format::write_json(m, out),
            Some(|b| motion_format::read_json(b).map(drop)),
        ),
        (
            "jsonl",
            |m, out| motion_format::write_jsonl(m, out),
            Some(|b| motion_format::read_jsonl(b).map(drop)),
        ),
        ("glb", |m, out| motion_format::write_glb(m, out), None),
        (
            "bvh",
            |m, out| motion_format::write_bvh(m, out),
            Some(|b| motion_format::read_bvh(b).map(drop)),
        ),
        ("npz", |m, out| motion_format::write_npz(m, out), None),
    ];
    println!(
        "{:<6} {:>10} {:>12} {:>12} {:>10}",
        "format", "write ms", "size MB", "deflate MB", "read ms"
    );
    for (name, write, read) in formats {
        let (write_s, bytes) = best_of(|| {
            let mut out = Vec::new();
            write(&motion, &mut out).unwrap();
            out
        });
        let read_ms = read.map_or("-".to_owned(), |read| {
            let (s, ()) = best_of(|| read(&bytes).unwrap());
            format!("{:.0}", s * 1e3)
        });
        println!(
            "{:<6} {:>10.0} {:>12.2} {:>12.2} {:>10}",
            name,
            write_s * 1e3,
            bytes.len() as f64 / 1e6,
            gzip_size(&bytes) as f64 / 1e6,
            read_ms
        );
    }
    println!("(best of {REPEATS}; times on this machine, one thread)");
}
