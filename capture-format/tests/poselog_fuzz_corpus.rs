//! Replays the `pose_log` fuzz corpus on stable, with the fuzz target's
//! body: no seed may panic, `ok_*` seeds must parse under auto-detection and
//! `bad_*` seeds must be rejected.

use capture_format::{InputFiles, PoseLogError, PoseLogFormat, ZipLimits, parse_pose_log};

const CORPUS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fuzz/corpus/pose_log");

fn run(data: &[u8]) -> Result<usize, PoseLogError> {
    let limits = ZipLimits {
        max_entries: 1_000,
        max_entry_bytes: 16 << 20,
        max_total_bytes: 64 << 20,
        max_ratio: 200,
    };
    let input = InputFiles::from_bytes("upload", data.to_vec(), &limits)?;
    for format in PoseLogFormat::ALL {
        let _ = parse_pose_log(&input, Some(format));
    }
    parse_pose_log(&input, None).map(|p| p.frames_kept)
}

#[test]
fn corpus_replays_without_panics() {
    let mut seeds: Vec<_> = std::fs::read_dir(CORPUS)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    seeds.sort();
    assert!(seeds.len() >= 15, "corpus has {} seeds", seeds.len());
    for path in seeds {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let data = std::fs::read(&path).unwrap();
        let result = run(&data);
        if name.starts_with("ok_") {
            let frames = result.unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(frames >= 2, "{name}");
        } else if name.starts_with("bad_") {
            assert!(result.is_err(), "{name} parsed");
        }
        // Every prefix of a seed is a truncated upload: still no panic.
        for cut in (0..data.len()).step_by(data.len() / 16 + 1) {
            let _ = run(&data[..cut]);
        }
    }
}
