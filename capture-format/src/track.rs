//! The camera track every pose-log parser produces.

use crate::geometry::RigidPose;

/// Which world the camera poses of a [`CameraTrack`] are expressed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceWorld {
    /// ARKit `.gravity` / `.gravityAndHeading` world: +y exactly up, origin at
    /// session start.
    ArkitGravity,
    /// The first camera frame is the world (Record3D): not gravity aligned, up
    /// must be given or estimated.
    FirstCamera,
    /// A world that is already z up (nerfstudio output, an object track
    /// exported from Blender).
    ZUp,
}

/// ARKit's `camera.trackingState`, when the exporter wrote it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TrackingState {
    /// No tracking state was recorded.
    #[default]
    Unknown,
    /// `.normal`.
    Normal,
    /// `.limited(reason)`.
    Limited,
    /// `.notAvailable`.
    NotAvailable,
}

/// Pinhole intrinsics in pixels of the image they belong to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels from the left.
    pub cx: f64,
    /// Principal point y, pixels from the top.
    pub cy: f64,
    /// Image width and height, when known.
    pub size: Option<(u32, u32)>,
}

/// One camera pose sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraFrame {
    /// Seconds from the first kept frame of the track.
    pub time_s: f64,
    /// Camera-to-world `T_W_C`, GL camera axes.
    pub pose: RigidPose,
    /// Per-frame intrinsics, when the format has them.
    pub intrinsics: Option<Intrinsics>,
    /// Tracking state, when the format has it.
    pub tracking: TrackingState,
}

/// A camera trajectory in one fixed convention: camera-to-world, GL camera
/// axes, seconds from the first frame, strictly increasing time.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraTrack {
    /// The frames, sorted by time, duplicates removed.
    pub frames: Vec<CameraFrame>,
    /// The world the poses are in.
    pub world: SourceWorld,
    /// The source's absolute time of the first frame, in seconds (its own
    /// clock: uptime or UNIX time), for matching to other files.
    pub time_origin_s: f64,
}
