//! Fuzzes the rig-offset JSON reader: never a panic, and an accepted offset
//! is a finite rigid transform with a unit quaternion.

#![no_main]

use capture_format::offset::parse_rig_offset;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(offset) = parse_rig_offset(data) {
        let pose = offset.obj_from_cam;
        assert!(pose.translation.is_finite());
        assert!(pose.translation.length() <= 10.0);
        assert!((pose.rotation.length() - 1.0).abs() < 1e-9);
    }
});
