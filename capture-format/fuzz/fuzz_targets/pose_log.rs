//! Fuzz target `pose_log`: arbitrary bytes as an upload (a single file or a
//! zip), through `InputFiles::from_bytes` and every pose-log parser, must
//! never panic. Run with `cargo +nightly fuzz run pose_log` from
//! `capture-format/`; the seed corpus is `fuzz/corpus/pose_log/` and is
//! replayed by the `poselog_fuzz_corpus` test on stable.

#![no_main]

use capture_format::{InputFiles, PoseLogFormat, ZipLimits, parse_pose_log};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let limits = ZipLimits {
        max_entries: 1_000,
        max_entry_bytes: 16 << 20,
        max_total_bytes: 64 << 20,
        max_ratio: 200,
    };
    let Ok(input) = InputFiles::from_bytes("upload", data.to_vec(), &limits) else {
        return;
    };
    let _ = parse_pose_log(&input, None);
    for format in PoseLogFormat::ALL {
        let _ = parse_pose_log(&input, Some(format));
    }
});
