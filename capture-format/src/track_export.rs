//! Writes an [`ObjectTrack`] back out as our native pose log (`kind: object`,
//! `world: zup`), so `omomo inspect --track-out` produces a file that every
//! omomo tool — and the parser in this crate — reads again unchanged.
//!
//! Segments are written one after another with their own start times; the
//! time gap between them makes the parser split them again on re-reading.

use serde::Serialize;

use crate::object::ObjectTrack;
use crate::poselog::native::{FORMAT_ID, VERSION};

#[derive(Serialize)]
struct TrackFileV1<'a> {
    format: &'a str,
    version: u32,
    kind: &'a str,
    world: &'a str,
    time_unit: &'a str,
    fps: f64,
    frames: Vec<FrameV1>,
}

#[derive(Serialize)]
struct FrameV1 {
    timestamp: f64,
    position: [f64; 3],
    orientation: [f64; 4],
}

/// The track as a native pose-log JSON document (object-to-world poses,
/// internal z-up frame, seconds).
pub fn object_track_to_json(track: &ObjectTrack) -> String {
    let frames = track
        .segments
        .iter()
        .flat_map(|segment| {
            segment
                .poses
                .iter()
                .enumerate()
                .map(move |(i, pose)| FrameV1 {
                    timestamp: segment.start_time_s + i as f64 / track.fps,
                    position: pose.translation.to_array(),
                    orientation: pose.rotation.to_array(),
                })
        })
        .collect();
    let file = TrackFileV1 {
        format: FORMAT_ID,
        version: VERSION,
        kind: "object",
        world: "zup",
        time_unit: "s",
        fps: track.fps,
        frames,
    };
    // Plain numbers and strings: serialisation cannot fail (NaN would become
    // null, and tracks never hold NaN after cleaning).
    serde_json::to_string(&file).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::RigidPose;
    use crate::input::{InputFiles, ZipLimits};
    use crate::object::TrackSegment;
    use crate::poselog::{PoseKind, parse_pose_log};
    use glam::{DQuat, DVec3};

    #[test]
    fn written_track_parses_back_as_the_same_object_poses() {
        let poses: Vec<RigidPose> = (0..90)
            .map(|i| {
                let t = i as f64 / 30.0;
                RigidPose::new(
                    DQuat::from_rotation_z(0.5 * t) * DQuat::from_rotation_x(0.1 * t),
                    DVec3::new(0.3 * t, -0.2 * t, 0.4 + 0.05 * t),
                )
            })
            .collect();
        let track = ObjectTrack {
            fps: 30.0,
            segments: vec![TrackSegment {
                start_time_s: 0.0,
                poses: poses.clone(),
            }],
        };
        let json = object_track_to_json(&track);
        let input = InputFiles::from_bytes("track.json", json.into_bytes(), &ZipLimits::default())
            .expect("one json file");
        let parsed = parse_pose_log(&input, None).expect("our own file parses");
        assert_eq!(parsed.kind, PoseKind::Object);
        assert_eq!(parsed.track.frames.len(), poses.len());
        for (frame, pose) in parsed.track.frames.iter().zip(&poses) {
            assert!((frame.pose.translation - pose.translation).length() < 1e-9);
            assert!(frame.pose.rotation.dot(pose.rotation).abs() > 1.0 - 1e-12);
        }
    }
}
