//! The product of ingestion: an object track in the internal frame and the
//! object's mesh.

use glam::Vec3;

use crate::geometry::RigidPose;

/// Synthesis frame rate of the reference model, frames per second.
pub const SYNTHESIS_FPS: f64 = 30.0;

/// One contiguous run of object poses at a fixed rate (no gap inside).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackSegment {
    /// Time of the first pose, seconds from the start of the capture.
    pub start_time_s: f64,
    /// Object-to-world `T_W_O`, internal frame (z up, floor at z = 0),
    /// one per frame at [`ObjectTrack::fps`].
    pub poses: Vec<RigidPose>,
}

/// The object's motion: object-to-world poses in the internal frame (metres,
/// right-handed, z up, floor at z = 0), resampled to a fixed rate, split into
/// segments wherever the source had a gap or tracking loss.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectTrack {
    /// Frames per second of every segment (30 for synthesis).
    pub fps: f64,
    /// Segments in time order; never empty.
    pub segments: Vec<TrackSegment>,
}

impl ObjectTrack {
    /// Total number of frames over all segments.
    pub fn frame_count(&self) -> usize {
        self.segments.iter().map(|s| s.poses.len()).sum()
    }

    /// The longest segment (what synthesis uses by default).
    pub fn longest_segment(&self) -> Option<&TrackSegment> {
        self.segments.iter().max_by_key(|s| s.poses.len())
    }
}

/// A triangle mesh of the object in its own body frame, metres.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectMesh {
    /// Vertex positions in the object frame, metres (internal z up).
    pub vertices: Vec<Vec3>,
    /// Triangles as vertex indices, all in range.
    pub faces: Vec<[u32; 3]>,
}

impl ObjectMesh {
    /// Axis-aligned bounds `(min, max)`; `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let first = *self.vertices.first()?;
        Some(
            self.vertices
                .iter()
                .fold((first, first), |(lo, hi), v| (lo.min(*v), hi.max(*v))),
        )
    }
}
