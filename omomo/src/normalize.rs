//! Min–max normalisation of the 72 joint-position dimensions to [−1, 1], as
//! the reference model sees them.
//!
//! `x_n = 2 (x − min) / (max − min) − 1` per dimension, with `min`/`max` the
//! per-dimension extremes over every frame of every canonical **training**
//! window (`extract_min_max_mean_std_from_data` in `omomo_release`). The
//! dimensions are joint-major, `j0x, j0y, j0z, j1x, …`; the stage-1 hands are
//! dims 66..72 (joints 22 and 23, the palms) of the same statistics, so
//! stage-1 and stage-2 hand values live in one space. Rotations, object
//! centroids and BPS are not normalised.
//!
//! A dimension whose max equals its min (possible only on degenerate data)
//! would divide by zero in the reference; here its range is taken as
//! [`MIN_RANGE`], so both directions stay finite and invert each other.
//!
//! The bundle stores the statistics as `stats.json` ([`JointStatsFile`]) with
//! the reference's key names, `global_jpos_min` and `global_jpos_max`, each a
//! flat list of 72 numbers.

use std::ops::Range;

use glam::Vec3;
use motion_format::JOINT_COUNT;
use serde::{Deserialize, Serialize};

/// Joint-position dimensions of the model vector (24 joints × 3).
pub const JOINT_POSITION_DIM: usize = JOINT_COUNT * 3;
/// The two palm joints' dimensions (joints 22 and 23), the stage-1 target.
pub const HAND_DIMS: Range<usize> = 66..72;
/// Number of hand dimensions (left xyz, right xyz).
pub const HAND_DIM: usize = 6;
/// Smallest range used for a dimension, metres.
pub const MIN_RANGE: f32 = 1e-6;
/// Schema tag written into `stats.json`.
pub const STATS_SCHEMA: &str = "omomo.joint_stats.v1";

/// Errors of building, applying and reading normalisation statistics.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NormalizeError {
    /// Statistics need at least one frame.
    #[error("no frames to compute joint statistics from")]
    NoFrames,
    /// A joint position is NaN or infinite.
    #[error("joint {joint} of frame {frame} in window {window} is not finite: {value:?}")]
    NonFinite {
        /// Window index in the input.
        window: usize,
        /// Frame index within the window.
        frame: usize,
        /// Joint index.
        joint: usize,
        /// The value.
        value: [f32; 3],
    },
    /// A flat buffer's length is not a multiple of its row size.
    #[error("{what}: length {len} is not a multiple of {row}")]
    BadLength {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The row size it must be a multiple of.
        row: usize,
    },
    /// A statistics file has the wrong number of entries.
    #[error("stats field {field} has {found} values, expected {expected}")]
    WrongCount {
        /// The field name.
        field: &'static str,
        /// Values found.
        found: usize,
        /// Values expected.
        expected: usize,
    },
    /// A statistics entry is not finite or has `max < min`.
    #[error("stats dimension {dim}: min {min} and max {max} are not a finite range")]
    InvalidRange {
        /// Dimension index (0..72).
        dim: usize,
        /// Its min.
        min: f32,
        /// Its max.
        max: f32,
    },
    /// The schema tag names another format.
    #[error("stats schema {found:?} is not {expected:?}")]
    UnknownSchema {
        /// The tag found.
        found: String,
        /// The tag this version reads.
        expected: &'static str,
    },
    /// `stats.json` is not valid JSON of the expected shape.
    #[error("stats json: {0}")]
    Json(#[from] serde_json::Error),
}

/// Per-dimension extremes of the canonical training joint positions.
#[derive(Debug, Clone, PartialEq)]
pub struct JointStats {
    /// Minimum per dimension, metres, joint-major.
    pub min: [f32; JOINT_POSITION_DIM],
    /// Maximum per dimension, metres, joint-major.
    pub max: [f32; JOINT_POSITION_DIM],
}

/// `stats.json` as written to a model bundle (version 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointStatsFile {
    /// Always [`STATS_SCHEMA`]; absent in files converted from the
    /// reference pickle, which is accepted.
    #[serde(default = "default_schema")]
    pub schema: String,
    /// 72 per-dimension minima, joint-major, metres.
    pub global_jpos_min: Vec<f32>,
    /// 72 per-dimension maxima, joint-major, metres.
    pub global_jpos_max: Vec<f32>,
}

fn default_schema() -> String {
    STATS_SCHEMA.to_string()
}

impl JointStats {
    /// Extremes over every frame of every window (real frames only: leave
    /// padding out).
    pub fn from_windows<'a>(
        windows: impl IntoIterator<Item = &'a [[Vec3; JOINT_COUNT]]>,
    ) -> Result<Self, NormalizeError> {
        let mut min = [f32::INFINITY; JOINT_POSITION_DIM];
        let mut max = [f32::NEG_INFINITY; JOINT_POSITION_DIM];
        let mut frames = 0usize;
        for (w, window) in windows.into_iter().enumerate() {
            for (f, joints) in window.iter().enumerate() {
                for (j, p) in joints.iter().enumerate() {
                    if !p.is_finite() {
                        return Err(NormalizeError::NonFinite {
                            window: w,
                            frame: f,
                            joint: j,
                            value: p.to_array(),
                        });
                    }
                    for k in 0..3 {
                        min[3 * j + k] = min[3 * j + k].min(p[k]);
                        max[3 * j + k] = max[3 * j + k].max(p[k]);
                    }
                }
                frames += 1;
            }
        }
        if frames == 0 {
            return Err(NormalizeError::NoFrames);
        }
        Ok(Self { min, max })
    }

    /// The range used for dimension `d` (never below [`MIN_RANGE`]).
    fn range(&self, d: usize) -> f32 {
        (self.max[d] - self.min[d]).max(MIN_RANGE)
    }

    fn normalize_dim(&self, d: usize, x: f32) -> f32 {
        2.0 * (x - self.min[d]) / self.range(d) - 1.0
    }

    fn denormalize_dim(&self, d: usize, x: f32) -> f32 {
        (x + 1.0) * 0.5 * self.range(d) + self.min[d]
    }

    /// One frame's joint positions → 72 normalised values.
    pub fn normalize(&self, joints: &[Vec3; JOINT_COUNT]) -> [f32; JOINT_POSITION_DIM] {
        std::array::from_fn(|d| self.normalize_dim(d, joints[d / 3][d % 3]))
    }

    /// 72 normalised values → one frame's joint positions, metres.
    pub fn denormalize(&self, values: &[f32; JOINT_POSITION_DIM]) -> [Vec3; JOINT_COUNT] {
        std::array::from_fn(|j| {
            Vec3::new(
                self.denormalize_dim(3 * j, values[3 * j]),
                self.denormalize_dim(3 * j + 1, values[3 * j + 1]),
                self.denormalize_dim(3 * j + 2, values[3 * j + 2]),
            )
        })
    }

    /// Normalises a flat buffer of frames in place. `values`: `[T, 72]`.
    pub fn normalize_in_place(&self, values: &mut [f32]) -> Result<(), NormalizeError> {
        self.map_rows(values, JOINT_POSITION_DIM, 0, Self::normalize_dim)
    }

    /// Inverse of [`Self::normalize_in_place`]. `values`: `[T, 72]`.
    pub fn denormalize_in_place(&self, values: &mut [f32]) -> Result<(), NormalizeError> {
        self.map_rows(values, JOINT_POSITION_DIM, 0, Self::denormalize_dim)
    }

    /// Left and right palm positions → the 6 stage-1 values.
    pub fn normalize_hands(&self, left: Vec3, right: Vec3) -> [f32; HAND_DIM] {
        let raw = [left.x, left.y, left.z, right.x, right.y, right.z];
        std::array::from_fn(|k| self.normalize_dim(HAND_DIMS.start + k, raw[k]))
    }

    /// The 6 stage-1 values → left and right palm positions, metres.
    pub fn denormalize_hands(&self, values: &[f32; HAND_DIM]) -> (Vec3, Vec3) {
        let d: [f32; HAND_DIM] =
            std::array::from_fn(|k| self.denormalize_dim(HAND_DIMS.start + k, values[k]));
        (Vec3::new(d[0], d[1], d[2]), Vec3::new(d[3], d[4], d[5]))
    }

    /// Normalises a flat buffer of hand rows in place. `values`: `[T, 6]`.
    pub fn normalize_hands_in_place(&self, values: &mut [f32]) -> Result<(), NormalizeError> {
        self.map_rows(values, HAND_DIM, HAND_DIMS.start, Self::normalize_dim)
    }

    /// Inverse of [`Self::normalize_hands_in_place`]. `values`: `[T, 6]`.
    pub fn denormalize_hands_in_place(&self, values: &mut [f32]) -> Result<(), NormalizeError> {
        self.map_rows(values, HAND_DIM, HAND_DIMS.start, Self::denormalize_dim)
    }

    /// Applies `f(dim, x)` to rows of `row` values mapped to dims
    /// `first_dim..first_dim + row`.
    fn map_rows(
        &self,
        values: &mut [f32],
        row: usize,
        first_dim: usize,
        f: fn(&Self, usize, f32) -> f32,
    ) -> Result<(), NormalizeError> {
        if !values.len().is_multiple_of(row) {
            return Err(NormalizeError::BadLength {
                what: if row == HAND_DIM {
                    "hand values"
                } else {
                    "joint position values"
                },
                len: values.len(),
                row,
            });
        }
        for chunk in values.chunks_exact_mut(row) {
            for (k, x) in chunk.iter_mut().enumerate() {
                *x = f(self, first_dim + k, *x);
            }
        }
        Ok(())
    }

    /// The file form, for `stats.json`.
    pub fn to_file(&self) -> JointStatsFile {
        JointStatsFile {
            schema: STATS_SCHEMA.to_string(),
            global_jpos_min: self.min.to_vec(),
            global_jpos_max: self.max.to_vec(),
        }
    }

    /// Checks and converts the file form.
    pub fn from_file(file: &JointStatsFile) -> Result<Self, NormalizeError> {
        if file.schema != STATS_SCHEMA {
            return Err(NormalizeError::UnknownSchema {
                found: file.schema.clone(),
                expected: STATS_SCHEMA,
            });
        }
        let take = |field: &'static str, v: &[f32]| -> Result<[f32; JOINT_POSITION_DIM], _> {
            v.try_into().map_err(|_| NormalizeError::WrongCount {
                field,
                found: v.len(),
                expected: JOINT_POSITION_DIM,
            })
        };
        let min = take("global_jpos_min", &file.global_jpos_min)?;
        let max = take("global_jpos_max", &file.global_jpos_max)?;
        for dim in 0..JOINT_POSITION_DIM {
            if !(min[dim].is_finite() && max[dim].is_finite() && max[dim] >= min[dim]) {
                return Err(NormalizeError::InvalidRange {
                    dim,
                    min: min[dim],
                    max: max[dim],
                });
            }
        }
        Ok(Self { min, max })
    }

    /// Reads `stats.json` text.
    pub fn from_json(text: &str) -> Result<Self, NormalizeError> {
        Self::from_file(&serde_json::from_str(text)?)
    }

    /// Writes `stats.json` text (pretty-printed).
    pub fn to_json(&self) -> Result<String, NormalizeError> {
        Ok(serde_json::to_string_pretty(&self.to_file())?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(seed: f32) -> [Vec3; JOINT_COUNT] {
        std::array::from_fn(|j| {
            let j = j as f32;
            Vec3::new(
                (seed + j).sin(),
                (seed * 1.3 + j).cos() * 0.5,
                0.04 * j + seed * 0.01,
            )
        })
    }

    fn stats() -> JointStats {
        let windows: Vec<Vec<[Vec3; JOINT_COUNT]>> = (0..3)
            .map(|w| (0..10).map(|f| frame((w * 10 + f) as f32 * 0.37)).collect())
            .collect();
        JointStats::from_windows(windows.iter().map(|w| w.as_slice())).expect("stats")
    }

    #[test]
    fn training_frames_map_into_minus_one_one_with_the_extremes_hit() {
        let s = stats();
        let mut hit_low = [false; JOINT_POSITION_DIM];
        let mut hit_high = [false; JOINT_POSITION_DIM];
        for i in 0..30 {
            let n = s.normalize(&frame(i as f32 * 0.37));
            for d in 0..JOINT_POSITION_DIM {
                assert!(
                    (-1.0 - 1e-6..=1.0 + 1e-6).contains(&n[d]),
                    "dim {d}: {}",
                    n[d]
                );
                hit_low[d] |= (n[d] + 1.0).abs() < 1e-6;
                hit_high[d] |= (n[d] - 1.0).abs() < 1e-6;
            }
        }
        assert!(hit_low.iter().all(|h| *h) && hit_high.iter().all(|h| *h));
    }

    #[test]
    fn formula_is_the_reference_one() {
        let s = stats();
        let f = frame(100.0);
        let n = s.normalize(&f);
        let d = 31; // joint 10, y
        let want = 2.0 * (f[10].y - s.min[d]) / (s.max[d] - s.min[d]) - 1.0;
        assert!((n[d] - want).abs() < 1e-6);
    }

    #[test]
    fn denormalize_inverts_normalize_full_and_hands() {
        let s = stats();
        let f = frame(7.7);
        let back = s.denormalize(&s.normalize(&f));
        for j in 0..JOINT_COUNT {
            assert!((back[j] - f[j]).length() < 1e-5);
        }
        let h = s.normalize_hands(f[22], f[23]);
        let full = s.normalize(&f);
        assert_eq!(&h[..], &full[HAND_DIMS]);
        let (l, r) = s.denormalize_hands(&h);
        assert!((l - f[22]).length() < 1e-5 && (r - f[23]).length() < 1e-5);
        let mut flat: Vec<f32> = [f, frame(1.0)]
            .iter()
            .flatten()
            .flat_map(|v| v.to_array())
            .collect();
        let original = flat.clone();
        s.normalize_in_place(&mut flat).expect("72-multiple");
        assert_eq!(&flat[..72], &full[..]);
        s.denormalize_in_place(&mut flat).expect("72-multiple");
        assert!(
            flat.iter()
                .zip(&original)
                .all(|(a, b)| (a - b).abs() < 1e-5)
        );
        let mut hands = vec![h[0], h[1], h[2], h[3], h[4], h[5]];
        s.denormalize_hands_in_place(&mut hands)
            .expect("6-multiple");
        assert!((hands[4] - f[23].y).abs() < 1e-5);
        assert!(matches!(
            s.normalize_hands_in_place(&mut [0.0; 7]),
            Err(NormalizeError::BadLength { row: 6, .. })
        ));
    }

    #[test]
    fn constant_dimensions_stay_finite_and_invertible() {
        let f = [Vec3::new(0.0, 1.0, 2.0); JOINT_COUNT];
        let s = JointStats::from_windows([&[f, f][..]]).expect("stats");
        let n = s.normalize(&f);
        assert!(n.iter().all(|x| x.is_finite()));
        let back = s.denormalize(&n);
        assert!((back[3] - f[3]).length() < 1e-6);
    }

    #[test]
    fn empty_or_non_finite_input_is_an_error() {
        assert!(matches!(
            JointStats::from_windows(std::iter::empty()),
            Err(NormalizeError::NoFrames)
        ));
        let mut f = frame(0.0);
        f[5].z = f32::NAN;
        assert!(matches!(
            JointStats::from_windows([&[frame(1.0), f][..]]),
            Err(NormalizeError::NonFinite {
                window: 0,
                frame: 1,
                joint: 5,
                ..
            })
        ));
    }

    #[test]
    fn stats_json_round_trips_exactly_with_reference_keys() {
        let s = stats();
        let text = s.to_json().expect("json");
        assert!(text.contains("\"global_jpos_min\"") && text.contains("\"global_jpos_max\""));
        assert_eq!(JointStats::from_json(&text).expect("read back"), s);
        // A file converted from the reference pickle has no schema tag.
        let bare = format!(
            "{{\"global_jpos_min\": {:?}, \"global_jpos_max\": {:?}, \"global_jvel_min\": [0]}}",
            s.min.to_vec(),
            s.max.to_vec()
        );
        assert_eq!(JointStats::from_json(&bare).expect("bare"), s);
    }

    #[test]
    fn malformed_stats_files_are_rejected() {
        let s = stats();
        let mut file = s.to_file();
        file.global_jpos_max.pop();
        assert!(matches!(
            JointStats::from_file(&file),
            Err(NormalizeError::WrongCount {
                field: "global_jpos_max",
                found: 71,
                ..
            })
        ));
        let mut file = s.to_file();
        file.global_jpos_max[4] = file.global_jpos_min[4] - 1.0;
        assert!(matches!(
            JointStats::from_file(&file),
            Err(NormalizeError::InvalidRange { dim: 4, .. })
        ));
        let mut file = s.to_file();
        file.schema = "omomo.joint_stats.v9".into();
        assert!(matches!(
            JointStats::from_file(&file),
            Err(NormalizeError::UnknownSchema { .. })
        ));
        assert!(matches!(
            JointStats::from_json("{"),
            Err(NormalizeError::Json(_))
        ));
    }
}
