//! ARKit pose logs and reconstructed object meshes in; a clean, gravity-aligned
//! [`ObjectTrack`] and an [`ObjectMesh`] out.
//!
//! This crate owns the *front door* of omomo: it reads whatever an iPhone app
//! exported (our native JSON, Stray Scanner, Record3D, Polycam, nerfstudio /
//! NeRFCapture, ARKit-Data-Logger, ios_logger, 3D Scanner App, or a zip of any
//! of those), turns it into one [`CameraTrack`], applies the camera-to-object
//! rig offset, puts the floor at z = 0 in a z-up metre frame and resamples to
//! 30 fps. Every parse returns a report that says what was detected and what
//! was dropped.
//!
//! It must not know about models, tensors, HTTP or databases: it is a leaf
//! format crate that depends on no other workspace crate.
//!
//! Conventions (see `ARCHITECTURE.md`):
//! - [`CameraTrack`] poses are camera-to-world, **GL camera axes** (x right,
//!   y up, looking down -z), in the source app's world ([`SourceWorld`]), with
//!   time in seconds from the first kept frame.
//! - [`ObjectTrack`] poses are object-to-world in the **internal frame**:
//!   metres, right-handed, z up, floor at z = 0.
//! - The world geometry is the uploaded file's: `T_world_obj(t) · v` for `v`
//!   as written in the mesh file (after unit scaling) is where
//!   `track · mesh` puts every vertex, whatever up axis the mesh was read
//!   with ([`MeshFrame`]); the rig offset and native object tracks are given
//!   in the file's frame.

pub mod capture;
pub mod clean;
pub mod floor;
pub mod geometry;
pub mod input;
pub mod mesh;
pub mod object;
pub mod offset;
pub mod poselog;
pub mod report;
pub mod resample;
pub mod track;
pub mod track_export;

pub use capture::{Capture, CaptureError, CaptureOptions, build_capture, load_capture};
pub use geometry::RigidPose;
pub use input::{InputError, InputFile, InputFiles, ZipLimits};
pub use mesh::{
    MeshError, MeshFrame, MeshOptions, MeshReport, MeshUnit, UpAxis, UpAxisSource, load_mesh,
};
pub use object::{ObjectMesh, ObjectTrack, SYNTHESIS_FPS, TrackSegment};
pub use offset::{Calibration, OffsetError, RigOffset, calibrate_offset, parse_rig_offset};
pub use poselog::{
    ParseOptions, ParsedPoseLog, PoseKind, PoseLogError, PoseLogFormat, detect_format,
    parse_pose_log, parse_pose_log_with,
};
pub use report::CaptureReport;
pub use track::{CameraFrame, CameraTrack, Intrinsics, SourceWorld, TrackingState};
pub use track_export::object_track_to_json;
