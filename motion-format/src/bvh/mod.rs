//! BVH (BioVision Hierarchy): a writer for [`HumanMotion`](crate::HumanMotion) and a general
//! reader ([`read_bvh`] → [`BvhClip`]) for any hierarchy, channel order and
//! rotation order, with forward kinematics ([`BvhClip::world_positions`]).
//!
//! # What [`write_bvh`] writes
//!
//! - **y up, metres, body facing +z** (the internal z-up frame turned by
//!   [`crate::rotation::INTERNAL_TO_Y_UP`]), which is what Blender's importer
//!   (y up by default; set its scale to 1) and three.js `BVHLoader` expect.
//! - `ROOT pelvis` with 6 channels `Xposition Yposition Zposition Zrotation
//!   Xrotation Yrotation`; its `OFFSET` is the rest pelvis position, and the
//!   position channels hold the absolute pelvis position (they replace the
//!   offset, as Blender and three.js read them).
//! - Every other rotated joint as a `JOINT` with `Zrotation Xrotation
//!   Yrotation` (ZXY Euler angles in degrees, applied in channel order,
//!   `R = Rz · Rx · Ry`), offsets from the motion's skeleton.
//! - The palms as the wrists' `End Site`s (they have no rotation); the head
//!   and the feet get short `End Site`s (crown, toe tip) so every bone has a
//!   length.
//! - `Frame Time: 1/fps`; positions with 6 decimals (1 µm), angles with 4.
//!
//! # What [`read_bvh`] reads
//!
//! `HIERARCHY` with one or more `ROOT`s, `JOINT`, `End Site`, `OFFSET`,
//! `CHANNELS` with any of the six channel names in any order, then `MOTION`,
//! `Frames:`, `Frame Time:` and the frame values (whitespace-separated; line
//! breaks are not significant). End Sites become joints without channels named
//! `<parent>_end`. When the number of rows differs from `Frames:` (some
//! exporters miscount), every complete row is kept and a
//! [`BvhWarning::FrameCountMismatch`] is returned in [`BvhClip::warnings`].

mod read;
mod write;

use glam::{Quat, Vec3};

pub use read::read_bvh;
pub use write::write_bvh;

use crate::error::MotionError;

/// One BVH channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BvhChannel {
    /// Translation along x.
    Xposition,
    /// Translation along y.
    Yposition,
    /// Translation along z.
    Zposition,
    /// Rotation about x, degrees.
    Xrotation,
    /// Rotation about y, degrees.
    Yrotation,
    /// Rotation about z, degrees.
    Zrotation,
}

impl BvhChannel {
    /// The channel's name in a BVH file.
    pub fn name(self) -> &'static str {
        match self {
            BvhChannel::Xposition => "Xposition",
            BvhChannel::Yposition => "Yposition",
            BvhChannel::Zposition => "Zposition",
            BvhChannel::Xrotation => "Xrotation",
            BvhChannel::Yrotation => "Yrotation",
            BvhChannel::Zrotation => "Zrotation",
        }
    }

    /// The channel of a BVH name (case-insensitive, as some exporters vary).
    pub fn from_name(name: &str) -> Option<Self> {
        const ALL: [BvhChannel; 6] = [
            BvhChannel::Xposition,
            BvhChannel::Yposition,
            BvhChannel::Zposition,
            BvhChannel::Xrotation,
            BvhChannel::Yrotation,
            BvhChannel::Zrotation,
        ];
        ALL.into_iter()
            .find(|c| c.name().eq_ignore_ascii_case(name))
    }
}

/// A joint (or End Site) of a BVH hierarchy.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    /// Name as in the file; End Sites are named `<parent>_end`.
    pub name: String,
    /// Index of the parent joint in [`BvhClip::joints`], `None` for roots.
    /// Parents always come before their children.
    pub parent: Option<usize>,
    /// Rest offset from the parent, file units and axes.
    pub offset: Vec3,
    /// The joint's channels in file order (empty for End Sites).
    pub channels: Vec<BvhChannel>,
    /// Index of this joint's first channel within a frame row.
    pub first_channel: usize,
    /// The joint is an `End Site`.
    pub is_end_site: bool,
}

/// Something odd in a BVH file that did not stop it from loading.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum BvhWarning {
    /// `Frames:` disagrees with the number of complete rows; all rows are kept.
    FrameCountMismatch {
        /// The count in the header.
        declared: usize,
        /// The number of rows in the file.
        found: usize,
    },
}

/// A loaded BVH file.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhClip {
    /// Every joint and End Site in file order.
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame (`Frame Time:`).
    pub frame_time: f32,
    /// One row of channel values per frame, in channel declaration order.
    pub frames: Vec<Vec<f32>>,
    /// What was odd about the file.
    pub warnings: Vec<BvhWarning>,
}

impl BvhClip {
    /// Number of channels per frame.
    pub fn channel_count(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Frames per second (`1 / frame_time`).
    pub fn fps(&self) -> f32 {
        1.0 / self.frame_time
    }

    /// The index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The local translation and rotation of every joint at `frame`: the
    /// offset, with any position channel replacing its component, and the
    /// product of the rotation channels in channel order.
    pub fn local_transforms(&self, frame: usize) -> Result<Vec<(Vec3, Quat)>, MotionError> {
        let row = self
            .frames
            .get(frame)
            .ok_or(MotionError::BvhFrameOutOfRange {
                frame,
                frame_count: self.frames.len(),
            })?;
        Ok(self
            .joints
            .iter()
            .map(|joint| {
                let mut translation = joint.offset;
                let mut rotation = Quat::IDENTITY;
                for (k, channel) in joint.channels.iter().enumerate() {
                    // The reader guarantees one value per channel in every row.
                    let value = row[joint.first_channel + k];
                    match channel {
                        BvhChannel::Xposition => translation.x = value,
                        BvhChannel::Yposition => translation.y = value,
                        BvhChannel::Zposition => translation.z = value,
                        BvhChannel::Xrotation => {
                            rotation *= Quat::from_rotation_x(value.to_radians())
                        }
                        BvhChannel::Yrotation => {
                            rotation *= Quat::from_rotation_y(value.to_radians())
                        }
                        BvhChannel::Zrotation => {
                            rotation *= Quat::from_rotation_z(value.to_radians())
                        }
                    }
                }
                (translation, rotation)
            })
            .collect())
    }

    /// World position and rotation of every joint at `frame`, by forward
    /// kinematics over [`Self::local_transforms`].
    pub fn world_transforms(&self, frame: usize) -> Result<Vec<(Vec3, Quat)>, MotionError> {
        let mut world = self.local_transforms(frame)?;
        for j in 0..world.len() {
            if let Some(p) = self.joints[j].parent {
                // Parents precede children, so world[p] is final.
                let (parent_pos, parent_rot) = world[p];
                let (t, r) = world[j];
                world[j] = (parent_pos + parent_rot * t, parent_rot * r);
            }
        }
        Ok(world)
    }

    /// World position of every joint at `frame`, file units and axes.
    pub fn world_positions(&self, frame: usize) -> Result<Vec<Vec3>, MotionError> {
        Ok(self
            .world_transforms(frame)?
            .into_iter()
            .map(|(p, _)| p)
            .collect())
    }
}

/// ZXY Euler angles (radians) of a rotation, `R = Rz(z) · Rx(x) · Ry(y)`,
/// returned in channel order `(z, x, y)`.
pub(crate) fn euler_zxy(q: Quat) -> (f64, f64, f64) {
    let q = q.as_dquat().normalize();
    let m = glam::DMat3::from_quat(q);
    // Row/column access: m.col(c)[r] is the element at row r, column c.
    let r = |row: usize, col: usize| m.col(col)[row];
    let sin_x = r(2, 1).clamp(-1.0, 1.0);
    let x = sin_x.asin();
    if sin_x.abs() < 1.0 - 1e-9 {
        let z = (-r(0, 1)).atan2(r(1, 1));
        let y = (-r(2, 0)).atan2(r(2, 2));
        (z, x, y)
    } else {
        // Gimbal lock: only z ± y is determined; put it all in z.
        let z = r(1, 0).atan2(r(0, 0));
        (z, x, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_zxy_reproduces_rotation() {
        for (a, b, c) in [
            (0.3, -0.7, 1.9),
            (-2.5, 0.2, 0.1),
            (0.0, std::f32::consts::FRAC_PI_2, 0.4),
            (1.0, -std::f32::consts::FRAC_PI_2, 0.0),
        ] {
            let q = Quat::from_rotation_z(a) * Quat::from_rotation_x(b) * Quat::from_rotation_y(c);
            let (z, x, y) = euler_zxy(q);
            let back = Quat::from_rotation_z(z as f32)
                * Quat::from_rotation_x(x as f32)
                * Quat::from_rotation_y(y as f32);
            assert!(back.dot(q).abs() > 1.0 - 1e-6, "{a} {b} {c}");
        }
    }
}
