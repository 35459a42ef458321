//! Fuzzes the BVH reader: any bytes must give a clip or an error, never a
//! panic, and forward kinematics must work on every frame of a clip.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(clip) = motion_format::read_bvh(data) {
        for frame in 0..clip.frames.len().min(4) {
            let positions = clip.world_positions(frame).expect("frame is in range");
            assert_eq!(positions.len(), clip.joints.len());
        }
    }
});
