//! The capture report: everything [`crate::capture::build_capture`] detected,
//! assumed, dropped and warned about, as a domain type plus two renderings —
//! versioned JSON (through a separate serde wire struct, so the domain type
//! stays free to change) and plain text for people.

use glam::{DVec3, Vec3};
use serde::Serialize;

use crate::clean::{DroppedFrames, Gap, TimeUnit};
use crate::floor::{Floor, FloorMethod, Gravity, GravityMethod};
use crate::geometry::RigidPose;
use crate::mesh::{MeshFrame, MeshReport, UnitSource};
use crate::offset::OffsetSource;
use crate::poselog::{PoseKind, PoseLogFormat};

/// Version of the JSON rendering ([`CaptureReport::to_json`]).
pub const REPORT_VERSION: u32 = 1;

/// One output segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentReport {
    /// First output frame, seconds from the first kept source frame.
    pub start_time_s: f64,
    /// From first to last output frame, seconds.
    pub duration_s: f64,
    /// Source frames it was resampled from.
    pub source_frames: usize,
    /// Output frames at the report's `fps`.
    pub frames: usize,
    /// Short gaps inside it that were interpolated across.
    pub bridged_gaps: usize,
}

/// The rig offset that was applied.
#[derive(Debug, Clone, PartialEq)]
pub struct OffsetReport {
    /// False when the log held object poses and no offset was needed.
    pub applied: bool,
    /// Given, calibrated or the default assumption.
    pub source: OffsetSource,
    /// `T_obj_cam`, GL camera axes, metres.
    pub obj_from_cam: RigidPose,
    /// The mesh the offset file says it was measured against.
    pub mesh: Option<String>,
}

/// What building a capture found and decided.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureReport {
    /// The detected (or forced) pose-log format.
    pub format: PoseLogFormat,
    /// Camera or object poses.
    pub pose_kind: PoseKind,
    /// The conventions the parser applied, in words.
    pub conventions: String,
    /// The file the poses came from.
    pub source_file: String,
    /// The source's timestamp unit.
    pub time_unit: TimeUnit,
    /// Pose rows in the source.
    pub rows_read: usize,
    /// Rows kept after cleaning.
    pub frames_kept: usize,
    /// Rows dropped, by reason.
    pub dropped: Vec<DroppedFrames>,
    /// First to last kept frame, seconds.
    pub duration_s: f64,
    /// Median source rate, Hz.
    pub rate_hz: f64,
    /// Time gaps, never interpolated across.
    pub gaps: Vec<Gap>,
    /// Spans of lost tracking, seconds from the first kept frame.
    pub tracking_loss: Vec<(f64, f64)>,
    /// The output segments.
    pub segments: Vec<SegmentReport>,
    /// How up was found.
    pub gravity: Gravity,
    /// How the floor was found.
    pub floor: Floor,
    /// The rig offset used.
    pub offset: OffsetReport,
    /// How the mesh was re-expressed from its file (the up axis used).
    pub mesh_frame: MeshFrame,
    /// The mesh, when it was loaded from a file.
    pub mesh: Option<MeshReport>,
    /// Output frames per second.
    pub fps: f64,
    /// Everything the user should read, most important first.
    pub warnings: Vec<String>,
}

#[derive(Serialize)]
struct ReportWire<'a> {
    report_version: u32,
    format: &'a str,
    pose_kind: &'a str,
    conventions: &'a str,
    source_file: &'a str,
    time_unit: &'a str,
    frames: FramesWire,
    duration_s: f64,
    rate_hz: f64,
    gaps: Vec<GapWire>,
    tracking_loss: Vec<[f64; 2]>,
    segments: Vec<SegmentWire>,
    gravity: GravityWire,
    floor: FloorWire,
    offset: OffsetWire<'a>,
    mesh: Option<MeshWire<'a>>,
    fps: f64,
    warnings: &'a [String],
}

#[derive(Serialize)]
struct FramesWire {
    read: usize,
    kept: usize,
    output: usize,
    dropped: Vec<DroppedWire>,
}

#[derive(Serialize)]
struct DroppedWire {
    reason: &'static str,
    count: usize,
    first_row: usize,
}

#[derive(Serialize)]
struct GapWire {
    after_time_s: f64,
    duration_s: f64,
}

#[derive(Serialize)]
struct SegmentWire {
    start_time_s: f64,
    duration_s: f64,
    source_frames: usize,
    frames: usize,
    bridged_gaps: usize,
}

#[derive(Serialize)]
struct GravityWire {
    method: &'static str,
    up_in_source_world: [f64; 3],
    #[serde(skip_serializing_if = "Option::is_none")]
    concentration: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    rest_time_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    camera_disagreement_deg: Option<f64>,
}

#[derive(Serialize)]
struct FloorWire {
    method: &'static str,
    height_m: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    anchors: Option<usize>,
}

#[derive(Serialize)]
struct OffsetWire<'a> {
    applied: bool,
    source: &'static str,
    camera_axes: &'static str,
    translation_m: [f64; 3],
    rotation_xyzw: [f64; 4],
    mesh: Option<&'a str>,
}

#[derive(Serialize)]
struct MeshWire<'a> {
    source_name: &'a str,
    format: &'static str,
    vertices: usize,
    faces: usize,
    degenerate_faces: usize,
    up_axis: &'static str,
    up_axis_source: &'static str,
    unit: &'static str,
    unit_source: &'static str,
    bounds_min_m: [f32; 3],
    bounds_max_m: [f32; 3],
    extent_m: [f32; 3],
    centroid_m: [f32; 3],
    lowest_point_m: [f32; 3],
    warnings: &'a [String],
}

fn offset_source_name(source: OffsetSource) -> &'static str {
    match source {
        OffsetSource::Given => "given",
        OffsetSource::Calibrated => "calibrated",
        OffsetSource::Default => "default_identity",
    }
}

fn unit_source_name(source: UnitSource) -> &'static str {
    match source {
        UnitSource::Given => "given",
        UnitSource::Assumed => "assumed",
        UnitSource::Detected => "detected",
    }
}

fn pose_kind_name(kind: PoseKind) -> &'static str {
    match kind {
        PoseKind::Camera => "camera",
        PoseKind::Object => "object",
    }
}

fn mesh_wire(mesh: &MeshReport) -> MeshWire<'_> {
    MeshWire {
        source_name: &mesh.source_name,
        format: mesh.format.name(),
        vertices: mesh.vertex_count,
        faces: mesh.face_count,
        degenerate_faces: mesh.degenerate_faces,
        up_axis: mesh.up_axis.name(),
        up_axis_source: mesh.up_axis_source.name(),
        unit: mesh.unit.symbol(),
        unit_source: unit_source_name(mesh.unit_source),
        bounds_min_m: mesh.bounds_min.to_array(),
        bounds_max_m: mesh.bounds_max.to_array(),
        extent_m: mesh.extent_m().to_array(),
        centroid_m: mesh.centroid.to_array(),
        lowest_point_m: mesh.lowest_point.to_array(),
        warnings: &mesh.warnings,
    }
}

impl CaptureReport {
    /// Output frames over all segments.
    pub fn output_frames(&self) -> usize {
        self.segments.iter().map(|s| s.frames).sum()
    }

    /// The report as versioned JSON (`report_version` 1). Top-level keys:
    /// `format`, `pose_kind`, `conventions`, `source_file`, `time_unit`,
    /// `frames` (`read`, `kept`, `output`, `dropped`), `duration_s`,
    /// `rate_hz`, `gaps`, `tracking_loss`, `segments`, `gravity`, `floor`,
    /// `offset`, `mesh`, `fps`, `warnings`.
    pub fn to_json(&self) -> serde_json::Value {
        let concentration = match self.gravity.method {
            GravityMethod::CameraUpAxis { concentration, .. } => Some(concentration),
            _ => None,
        };
        let (rest_time_s, camera_disagreement_deg) = match self.gravity.method {
            GravityMethod::ObjectAtRest {
                time_s,
                camera_disagreement_deg,
            } => (Some(time_s), camera_disagreement_deg),
            _ => (None, None),
        };
        let anchors = match self.floor.method {
            FloorMethod::FloorAnchors { count } => Some(count),
            _ => None,
        };
        let pose = &self.offset.obj_from_cam;
        let wire = ReportWire {
            report_version: REPORT_VERSION,
            format: self.format.name(),
            pose_kind: pose_kind_name(self.pose_kind),
            conventions: &self.conventions,
            source_file: &self.source_file,
            time_unit: self.time_unit.name(),
            frames: FramesWire {
                read: self.rows_read,
                kept: self.frames_kept,
                output: self.output_frames(),
                dropped: self
                    .dropped
                    .iter()
                    .map(|d| DroppedWire {
                        reason: d.reason.describe(),
                        count: d.count,
                        first_row: d.first_row,
                    })
                    .collect(),
            },
            duration_s: self.duration_s,
            rate_hz: self.rate_hz,
            gaps: self
                .gaps
                .iter()
                .map(|g| GapWire {
                    after_time_s: g.after_time_s,
                    duration_s: g.duration_s,
                })
                .collect(),
            tracking_loss: self.tracking_loss.iter().map(|&(a, b)| [a, b]).collect(),
            segments: self
                .segments
                .iter()
                .map(|s| SegmentWire {
                    start_time_s: s.start_time_s,
                    duration_s: s.duration_s,
                    source_frames: s.source_frames,
                    frames: s.frames,
                    bridged_gaps: s.bridged_gaps,
                })
                .collect(),
            gravity: GravityWire {
                method: self.gravity.method.name(),
                up_in_source_world: self.gravity.up_source.to_array(),
                concentration,
                rest_time_s,
                camera_disagreement_deg,
            },
            floor: FloorWire {
                method: self.floor.method.name(),
                height_m: self.floor.height_m,
                anchors,
            },
            offset: OffsetWire {
                applied: self.offset.applied,
                source: offset_source_name(self.offset.source),
                camera_axes: "gl",
                translation_m: pose.translation.to_array(),
                rotation_xyzw: pose.rotation.to_array(),
                mesh: self.offset.mesh.as_deref(),
            },
            mesh: self.mesh.as_ref().map(mesh_wire),
            fps: self.fps,
            warnings: &self.warnings,
        };
        // Serialising plain structs of numbers and strings cannot fail (no
        // maps with non-string keys); NaN becomes null.
        serde_json::to_value(&wire).unwrap_or(serde_json::Value::Null)
    }

    /// The report as plain text for people, one fact per line, warnings last.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut out = String::new();
        let v3 = |v: DVec3| format!("({:.3}, {:.3}, {:.3})", v.x, v.y, v.z);
        let f3 = |v: Vec3| v3(v.as_dvec3());
        // Writing to a String cannot fail.
        let _ = writeln!(
            out,
            "pose log: {} ({} poses, {}), format {}",
            self.source_file,
            pose_kind_name(self.pose_kind),
            self.conventions,
            self.format.name()
        );
        let _ = writeln!(
            out,
            "frames: {} read, {} kept, {} output at {} fps; {:.2} s at {:.1} Hz (time unit {})",
            self.rows_read,
            self.frames_kept,
            self.output_frames(),
            self.fps,
            self.duration_s,
            self.rate_hz,
            self.time_unit.name()
        );
        for d in &self.dropped {
            let _ = writeln!(
                out,
                "  dropped {} ({}), first at row {}",
                d.count,
                d.reason.describe(),
                d.first_row
            );
        }
        for g in &self.gaps {
            let _ = writeln!(
                out,
                "  gap of {:.3} s after {:.3} s",
                g.duration_s, g.after_time_s
            );
        }
        for (a, b) in &self.tracking_loss {
            let _ = writeln!(out, "  tracking lost {a:.3}-{b:.3} s");
        }
        for (i, s) in self.segments.iter().enumerate() {
            let _ = writeln!(
                out,
                "segment {i}: starts {:.3} s, {:.3} s long, {} frames (from {} source frames, {} short gaps bridged)",
                s.start_time_s, s.duration_s, s.frames, s.source_frames, s.bridged_gaps
            );
        }
        let _ = writeln!(
            out,
            "gravity: {}, up in source world {}",
            self.gravity.method.name(),
            v3(self.gravity.up_source)
        );
        if let GravityMethod::ObjectAtRest {
            time_s,
            camera_disagreement_deg,
        } = self.gravity.method
        {
            let camera = camera_disagreement_deg.map_or(String::new(), |a| {
                format!(", {a:.1}° from the camera estimate")
            });
            let _ = writeln!(out, "  the object rests at {time_s:.2} s{camera}");
        }
        let _ = writeln!(
            out,
            "floor: {}, height {:.4} m",
            self.floor.method.name(),
            self.floor.height_m
        );
        let pose = &self.offset.obj_from_cam;
        let _ = writeln!(
            out,
            "rig offset T_obj_cam ({}{}): translation {} m, rotation xyzw ({:.4}, {:.4}, {:.4}, {:.4})",
            offset_source_name(self.offset.source),
            if self.offset.applied {
                ""
            } else {
                ", not applied"
            },
            v3(pose.translation),
            pose.rotation.x,
            pose.rotation.y,
            pose.rotation.z,
            pose.rotation.w
        );
        if let Some(mesh) = &self.mesh {
            let _ = writeln!(
                out,
                "mesh: {} ({}), {} vertices, {} triangles, unit {} ({}), up +{} ({})",
                mesh.source_name,
                mesh.format.name(),
                mesh.vertex_count,
                mesh.face_count,
                mesh.unit.symbol(),
                unit_source_name(mesh.unit_source),
                mesh.up_axis.name(),
                mesh.up_axis_source.name()
            );
            let _ = writeln!(
                out,
                "  bounds {} to {} m, centroid {}, lowest point {}",
                f3(mesh.bounds_min),
                f3(mesh.bounds_max),
                f3(mesh.centroid),
                f3(mesh.lowest_point)
            );
        }
        for w in &self.warnings {
            let _ = writeln!(out, "WARNING: {w}");
        }
        out
    }
}
