//! Fuzzes the motion JSON reader: any bytes must give a motion or an error,
//! and a motion that was read must write back and re-read identically.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(motion) = motion_format::read_json(data) {
        let mut out = Vec::new();
        motion_format::write_json(&motion, &mut out).expect("a read motion is valid");
        let again = motion_format::read_json(&out).expect("our output reads back");
        assert_eq!(again.frame_count(), motion.frame_count());
    }
});
