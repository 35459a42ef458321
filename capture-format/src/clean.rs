//! Cleaning shared by every pose-log format: time units, ordering,
//! duplicates, invalid poses, quaternion hemispheres, gaps and segments.
//!
//! Each parser in [`crate::poselog`] only decodes its own layout into raw
//! samples (time in the source's unit, a quaternion or a 3×3 matrix, a
//! translation) and states its conventions; the rules below are applied the
//! same way to all of them, so a Stray CSV and a Polycam folder with the same
//! defects are reported the same way:
//!
//! 1. Rows with a non-finite timestamp are dropped ([`DropReason::NanTimestamp`]).
//! 2. For formats whose row order is the recording order, rows that go back
//!    in time are counted; if more than half of the steps go back the time
//!    column is not a capture clock and parsing fails
//!    ([`PoseLogError::TimeNotIncreasing`]); if more than one step and more
//!    than 1 % of them go back, or any goes back by over 1 s, the file holds
//!    interleaved or appended streams ([`PoseLogError::TimeRunsBackwards`]);
//!    otherwise (an odd swapped row) the rows are sorted into place with a
//!    warning. Other formats are sorted silently.
//! 3. Poses: a non-finite value, or a zero quaternion, is [`DropReason::NanPose`];
//!    an exact identity pose (ARKit's "no tracking" output) is
//!    [`DropReason::IdentityPose`]; a `.limited` / `.notAvailable` tracking
//!    state is [`DropReason::TrackingNotNormal`]. Runs of these become
//!    `tracking_loss` spans. A rotation matrix with ‖RᵀR − I‖_F < 1e-2 and
//!    det > 0 is re-orthonormalised (polar decomposition via SVD), a
//!    quaternion with |‖q‖ − 1| < 1e-2 is normalised; anything further off is
//!    [`DropReason::NonOrthonormal`]; when that is most rows, the log is
//!    refused ([`PoseLogError::NotOrthonormal`]). When no kept pose ever
//!    leaves the identity rotation and the first position (identity rows
//!    dropped), tracking never started ([`PoseLogError::TrackingNeverInitialised`]).
//! 4. A later row with the same timestamp as a kept one is a
//!    [`DropReason::Duplicate`].
//! 5. CV camera axes are converted to GL (`R_gl = R_cv · F`), and neighbouring
//!    quaternions are put in one hemisphere (`q · q_prev < 0 → −q`).
//! 6. Time is re-based to the first kept frame; intervals longer than 1.5 ×
//!    the median interval, or than [`MAX_FRAME_INTERVAL_S`], are gaps, which
//!    split the track into segments that are never interpolated across. A
//!    log with no segment of 2 frames is refused ([`PoseLogError::NoSegment`]).

mod rotation;
mod timing;

use std::ops::Range;

use glam::{DMat3, DQuat, DVec3};

pub use rotation::{
    MAX_ORTHONORMAL_ERROR, RotationDefect, normalize_quat, orthonormalize, quat_from_matrix,
    unify_hemispheres,
};
pub use timing::{
    GAP_FACTOR, Gap, MAX_FRAME_INTERVAL_S, PLAUSIBLE_DT_S, TimeUnit, detect_time_unit, median,
    median_interval, split_at_gaps,
};

use crate::geometry::{RigidPose, gl_cv_flip};
use crate::poselog::PoseLogError;
use crate::track::{CameraFrame, CameraTrack, Intrinsics, SourceWorld, TrackingState};

/// Components below this make a pose "exactly" identity.
const IDENTITY_EPS: f64 = 1e-6;

/// Timestamps closer than this (seconds) are duplicates.
const DUPLICATE_EPS_S: f64 = 1e-9;

/// A step back in time longer than this (seconds) is never a swapped row:
/// rows out of order by one frame are milliseconds apart.
pub const MAX_BACKWARDS_JUMP_S: f64 = 1.0;

/// More steps back than this fraction (and more than one) means two
/// streams, not an odd swapped row.
pub const MAX_BACKWARDS_FRACTION: f64 = 0.01;

/// Why rows were not kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum DropReason {
    /// Same timestamp as an earlier kept row.
    Duplicate,
    /// The timestamp is NaN or infinite.
    NanTimestamp,
    /// A pose value is NaN or infinite, or the quaternion is zero.
    NanPose,
    /// Exactly the identity pose: ARKit's output while it is not tracking.
    IdentityPose,
    /// The rotation is too far from orthonormal to repair, or a reflection.
    NonOrthonormal,
    /// The recorded tracking state was `.limited` or `.notAvailable`.
    TrackingNotNormal,
}

impl DropReason {
    /// A short human-readable description.
    pub fn describe(self) -> &'static str {
        match self {
            DropReason::Duplicate => "duplicate timestamp",
            DropReason::NanTimestamp => "non-finite timestamp",
            DropReason::NanPose => "NaN or empty pose",
            DropReason::IdentityPose => "identity pose (tracking loss)",
            DropReason::NonOrthonormal => "rotation not orthonormal",
            DropReason::TrackingNotNormal => "tracking state not normal",
        }
    }

    fn is_tracking_loss(self) -> bool {
        matches!(
            self,
            DropReason::NanPose | DropReason::IdentityPose | DropReason::TrackingNotNormal
        )
    }
}

/// Rows dropped for one reason.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DroppedFrames {
    /// Why they were dropped.
    pub reason: DropReason,
    /// How many rows.
    pub count: usize,
    /// The first such row: a 1-based line number for text formats, a 0-based
    /// frame index for JSON arrays and frame-file folders.
    pub first_row: usize,
}

/// The mean world-down direction (world −y) seen in GL camera axes over a
/// y-up track. For a handheld phone it is ≈ −y when held in landscape with
/// the front camera on the left (ARKit's reference orientation), ≈ +x in upright
/// portrait, ≈ +y in the opposite landscape, and ≈ −x upside-down portrait.
pub fn mean_down_in_camera(frames: &[CameraFrame]) -> DVec3 {
    if frames.is_empty() {
        return DVec3::ZERO;
    }
    let sum: DVec3 = frames
        .iter()
        .map(|f| f.pose.rotation.conjugate() * DVec3::NEG_Y)
        .sum();
    sum / frames.len() as f64
}

/// A rotation as a source wrote it.
#[derive(Debug, Clone, Copy)]
pub(crate) enum RawRotation {
    /// Quaternion in glam order (x, y, z, w), not yet normalised.
    Quat(DQuat),
    /// A 3×3 matrix, not yet checked.
    Matrix(DMat3),
}

/// One pose as decoded from a file, before cleaning.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RawPose {
    /// Timestamp in the source's unit.
    pub time: f64,
    pub rotation: RawRotation,
    pub translation: DVec3,
    pub intrinsics: Option<Intrinsics>,
    pub tracking: TrackingState,
    /// 1-based line, or 0-based index, for reports.
    pub row: usize,
}

/// How a format's raw poses are to be read.
#[derive(Debug, Clone)]
pub(crate) struct CleanOptions {
    /// The file or folder, for errors.
    pub file: String,
    /// The source's unit, or `None` to detect it from the intervals.
    pub time_unit: Option<TimeUnit>,
    /// Rotations are CV camera axes and need the GL flip.
    pub camera_axes_cv: bool,
    /// Rows are in recording order, so going back in time is a defect.
    pub file_order_is_time_order: bool,
    /// The first pose is identity by definition (Record3D's first-camera
    /// world), not a tracking loss.
    pub first_identity_is_valid: bool,
}

/// A cleaned track and what cleaning found.
#[derive(Debug, Clone)]
pub(crate) struct Cleaned {
    pub track: CameraTrack,
    pub time_unit: TimeUnit,
    pub rows_read: usize,
    pub dropped: Vec<DroppedFrames>,
    pub tracking_loss: Vec<(f64, f64)>,
    pub segments: Vec<Range<usize>>,
    pub gaps: Vec<Gap>,
    pub native_rate_hz: f64,
    pub warnings: Vec<String>,
}

fn record(dropped: &mut Vec<DroppedFrames>, reason: DropReason, row: usize) {
    match dropped.iter_mut().find(|d| d.reason == reason) {
        Some(d) => {
            d.count += 1;
            d.first_row = d.first_row.min(row);
        }
        None => dropped.push(DroppedFrames {
            reason,
            count: 1,
            first_row: row,
        }),
    }
}

/// How far a rotation that cannot be repaired is off, for the error.
fn describe_defect(rotation: RawRotation, defect: RotationDefect) -> String {
    match (rotation, defect) {
        (_, RotationDefect::Reflection { det }) => {
            format!("determinant {det:.3}: a reflection, not a rotation")
        }
        (RawRotation::Matrix(m), RotationDefect::NotOrthonormal { error }) => {
            // The RMS row length: a uniformly scaled rotation shows its scale.
            let scale = ((m.x_axis.length_squared()
                + m.y_axis.length_squared()
                + m.z_axis.length_squared())
                / 3.0)
                .sqrt();
            format!(
                "‖RᵀR − I‖ = {error:.3}, at most {MAX_ORTHONORMAL_ERROR} is repaired; \
                 the rows are {scale:.3} long, not 1"
            )
        }
        (RawRotation::Quat(q), RotationDefect::NotOrthonormal { .. }) => format!(
            "quaternion length {:.3}, not 1 (at most {MAX_ORTHONORMAL_ERROR} off is repaired)",
            q.length()
        ),
        (_, RotationDefect::NotFinite) => "not finite".to_string(),
    }
}

fn validate(raw: &RawPose) -> Result<DQuat, (DropReason, Option<RotationDefect>)> {
    if !raw.translation.is_finite() {
        return Err((DropReason::NanPose, None));
    }
    let rotation = match raw.rotation {
        RawRotation::Quat(q) => normalize_quat(q),
        RawRotation::Matrix(m) => quat_from_matrix(m),
    };
    match rotation {
        Ok(q) => Ok(q),
        Err(RotationDefect::NotFinite) => Err((DropReason::NanPose, None)),
        Err(defect) => Err((DropReason::NonOrthonormal, Some(defect))),
    }
}

/// Whether a pose is the identity transform within 1e-6: ARKit's output
/// before world tracking starts, and all a FaceID recording holds.
pub(crate) fn is_identity(q: DQuat, t: DVec3) -> bool {
    q.xyz().abs().max_element() < IDENTITY_EPS
        && (q.w.abs() - 1.0).abs() < IDENTITY_EPS
        && t.abs().max_element() < IDENTITY_EPS
}

/// Applies the module's rules to one format's raw poses.
pub(crate) fn clean(
    mut rows: Vec<RawPose>,
    world: SourceWorld,
    opts: &CleanOptions,
) -> Result<Cleaned, PoseLogError> {
    let rows_read = rows.len();
    if rows_read == 0 {
        return Err(PoseLogError::NoFrames {
            file: opts.file.clone(),
        });
    }
    let mut dropped = Vec::new();
    let mut warnings = Vec::new();
    rows.retain(|r| {
        // Beyond 1e300 differences between timestamps can overflow.
        let ok = r.time.is_finite() && r.time.abs() < 1e300;
        if !ok {
            record(&mut dropped, DropReason::NanTimestamp, r.row);
        }
        ok
    });

    // The unit first: how far time runs back is judged in seconds.
    let unit = match opts.time_unit {
        Some(unit) => unit,
        None => {
            let times: Vec<f64> = rows.iter().map(|r| r.time).collect();
            match detect_time_unit(&times) {
                Some(unit) => {
                    warnings.push(format!(
                        "time unit not stated; inferred {} from the frame intervals",
                        unit.name()
                    ));
                    unit
                }
                None => {
                    warnings.push(
                        "time unit not stated and no unit gives a plausible frame interval; \
                         assumed seconds"
                            .to_string(),
                    );
                    TimeUnit::Seconds
                }
            }
        }
    };
    let scale = unit.seconds();

    let steps = rows.len().saturating_sub(1);
    // (row, seconds back) of every step that goes back in time.
    let backwards: Vec<(usize, f64)> = rows
        .windows(2)
        .filter(|w| w[1].time < w[0].time)
        .map(|w| (w[1].row, (w[0].time - w[1].time) * scale))
        .collect();
    let duplicates_in_order = rows.windows(2).filter(|w| w[1].time == w[0].time).count();
    if opts.file_order_is_time_order && !backwards.is_empty() {
        if steps >= 2 && backwards.len() * 2 > steps {
            return Err(PoseLogError::TimeNotIncreasing {
                file: opts.file.clone(),
                rows: rows_read,
                backwards: backwards.len(),
                duplicates: duplicates_in_order,
            });
        }
        let (first_row, first_back_s) = backwards[0];
        let largest_back_s = backwards.iter().map(|b| b.1).fold(0.0, f64::max);
        let many =
            backwards.len() > 1 && backwards.len() as f64 > MAX_BACKWARDS_FRACTION * steps as f64;
        if many || largest_back_s > MAX_BACKWARDS_JUMP_S {
            return Err(PoseLogError::TimeRunsBackwards {
                file: opts.file.clone(),
                row: first_row,
                first_back_s,
                largest_back_s,
                count: backwards.len(),
                steps,
            });
        }
        warnings.push(format!(
            "{} rows went back in time (first at row {first_row}, by {first_back_s:.3} s) and \
             were sorted into place",
            backwards.len(),
        ));
    }
    rows.sort_by(|a, b| a.time.total_cmp(&b.time));

    // Classify every row; runs of tracking-loss rows become spans.
    // Indices into `rows` of the kept rows, with their rotations.
    let mut kept: Vec<(usize, DQuat)> = Vec::with_capacity(rows.len());
    let mut loss_runs: Vec<(f64, f64)> = Vec::new();
    let mut current_loss: Option<(f64, f64)> = None;
    // The first rotation that could not be repaired: (row, how far off).
    let mut first_defect: Option<(usize, String)> = None;
    for (i, raw) in rows.iter().enumerate() {
        let verdict = match raw.tracking {
            TrackingState::Limited | TrackingState::NotAvailable => {
                Err(DropReason::TrackingNotNormal)
            }
            _ => match validate(raw) {
                Ok(q) => {
                    let allowed = opts.first_identity_is_valid && i == 0;
                    if !allowed && is_identity(q, raw.translation) {
                        Err(DropReason::IdentityPose)
                    } else {
                        Ok(q)
                    }
                }
                Err((reason, defect)) => {
                    if let Some(defect) = defect
                        && first_defect.as_ref().is_none_or(|(row, _)| raw.row < *row)
                    {
                        first_defect = Some((raw.row, describe_defect(raw.rotation, defect)));
                    }
                    Err(reason)
                }
            },
        };
        match verdict {
            Ok(q) => {
                if let Some(span) = current_loss.take() {
                    loss_runs.push(span);
                }
                if let Some((last, _)) = kept.last()
                    && (raw.time - rows[*last].time) * scale < DUPLICATE_EPS_S
                {
                    record(&mut dropped, DropReason::Duplicate, raw.row);
                    continue;
                }
                kept.push((i, q));
            }
            Err(reason) => {
                record(&mut dropped, reason, raw.row);
                if reason.is_tracking_loss() {
                    current_loss = Some(match current_loss {
                        Some((start, _)) => (start, raw.time),
                        None => (raw.time, raw.time),
                    });
                } else if let Some(span) = current_loss.take() {
                    loss_runs.push(span);
                }
            }
        }
    }
    if let Some(span) = current_loss.take() {
        loss_runs.push(span);
    }
    dropped.sort_by_key(|d| d.first_row);
    let dropped_for = |reason| {
        dropped
            .iter()
            .find(|d| d.reason == reason)
            .map_or(0, |d| d.count)
    };

    // Most rotations unusable: a scaled or wrongly laid out matrix, not the
    // odd corrupt row, so dropping them would hide the real defect.
    let non_orthonormal = dropped_for(DropReason::NonOrthonormal);
    if non_orthonormal * 2 > rows_read
        && let Some((row, detail)) = first_defect
    {
        return Err(PoseLogError::NotOrthonormal {
            file: opts.file.clone(),
            row,
            detail,
            count: non_orthonormal,
            rows: rows_read,
        });
    }
    // Identity rows are ARKit's output before tracking starts; when nothing
    // else is left, or what is left never leaves the identity rotation and
    // the first position, tracking never started.
    let identity_rows = dropped_for(DropReason::IdentityPose);
    let never_moves = kept.len() >= 2 && {
        let t_first = rows[kept[0].0].translation;
        kept.iter()
            .all(|&(i, q)| is_identity(q, rows[i].translation - t_first))
    };
    if never_moves || (identity_rows > 0 && kept.len() < 2) {
        return Err(PoseLogError::TrackingNeverInitialised {
            file: opts.file.clone(),
            rows: rows_read,
            identity_rows: identity_rows + if never_moves { kept.len() } else { 0 },
        });
    }

    match kept.len() {
        0 => {
            let worst = dropped.iter().max_by_key(|d| d.count);
            return Err(PoseLogError::AllFramesInvalid {
                file: opts.file.clone(),
                reason: worst.map_or_else(
                    || "no row has a finite timestamp".to_string(),
                    |d| {
                        format!(
                            "{} of {rows_read} rows: {} (first at row {})",
                            d.count,
                            d.reason.describe(),
                            d.first_row
                        )
                    },
                ),
            });
        }
        1 => {
            let duplicates = dropped
                .iter()
                .find(|d| d.reason == DropReason::Duplicate)
                .map_or(0, |d| d.count);
            if duplicates > 0 {
                return Err(PoseLogError::TimeNotIncreasing {
                    file: opts.file.clone(),
                    rows: rows_read,
                    backwards: backwards.len(),
                    duplicates,
                });
            }
            return Err(PoseLogError::TooFewFrames {
                file: opts.file.clone(),
                found: 1,
                need: 2,
            });
        }
        _ => {}
    }

    let t0 = rows[kept[0].0].time;
    let flip = gl_cv_flip();
    let mut frames: Vec<CameraFrame> = kept
        .iter()
        .map(|&(i, q)| {
            let raw = &rows[i];
            CameraFrame {
                time_s: (raw.time - t0) * scale,
                pose: RigidPose::new(
                    if opts.camera_axes_cv { q * flip } else { q },
                    raw.translation,
                ),
                intrinsics: raw.intrinsics,
                tracking: raw.tracking,
            }
        })
        .collect();
    // One hemisphere throughout (q · q_prev ≥ 0), as `unify_hemispheres`.
    for i in 1..frames.len() {
        let prev = frames[i - 1].pose.rotation;
        let q = &mut frames[i].pose.rotation;
        if q.dot(prev) < 0.0 {
            *q = -*q;
        }
    }
    let times: Vec<f64> = frames.iter().map(|f| f.time_s).collect();
    let (segments, gaps, median_dt) = split_at_gaps(&times);
    if segments.iter().all(|r| r.len() < 2)
        && let Some((k, longest)) = gaps
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.duration_s.total_cmp(&b.1.duration_s))
    {
        // Every frame is alone between gaps: nothing can be interpolated.
        // Gap k ends where segment k + 1 starts.
        let after_gap = segments.get(k + 1).map_or(0, |r| r.start);
        return Err(PoseLogError::NoSegment {
            file: opts.file.clone(),
            frames: frames.len(),
            row: kept.get(after_gap).map_or(0, |&(i, _)| rows[i].row),
            longest_gap_s: longest.duration_s,
        });
    }
    // Two or more frames with distinct times: the median is positive.
    let median_dt = median_dt.unwrap_or(1.0);
    if !PLAUSIBLE_DT_S.contains(&median_dt) {
        warnings.push(format!(
            "median frame interval is {median_dt:.6} s, outside the usual {:.4}-{:.1} s: \
             sparse keyframes or a wrong time unit",
            PLAUSIBLE_DT_S.start(),
            PLAUSIBLE_DT_S.end()
        ));
    }
    let tracking_loss = loss_runs
        .into_iter()
        .map(|(a, b)| ((a - t0) * scale, (b - t0) * scale))
        .collect();
    Ok(Cleaned {
        track: CameraTrack {
            frames,
            world,
            time_origin_s: t0 * scale,
        },
        time_unit: unit,
        rows_read,
        dropped,
        tracking_loss,
        segments,
        gaps,
        native_rate_hz: 1.0 / median_dt,
        warnings,
    })
}
