//! Fuzzes the motion JSON Lines reader: any bytes must give a motion or an
//! error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(motion) = motion_format::read_jsonl(data) {
        let mut out = Vec::new();
        motion_format::write_jsonl(&motion, &mut out).expect("a read motion is valid");
    }
});
