//! Per-window canonical frames: a rotation about the vertical axis plus a
//! horizontal shift that the model sees every window in.
//!
//! **Reference convention** (`rotate_at_frame_w_obj(..., floor_z=True)` and
//! `process_window_data` in `omomo_release`), [`CanonFrame::from_root`]:
//! rotate about z so that the first frame's root x-axis (the first column of
//! the root's global rotation; in the SMPL rest pose it points from the
//! pelvis to the left hip), projected onto the floor, becomes +x — so the
//! person faces −y — then shift horizontally so that the first frame's root
//! has x = y = 0. Height is never touched: the floor stays at z = 0. Human
//! and object get the same rigid transform: joint positions and object
//! translations are rotated and shifted, global joint rotations and object
//! rotations are left-multiplied by `R_yaw⁻¹`. (The reference zeroes the SMPL
//! `trans`, which is the pelvis plus the per-subject `trans2joint`; here the
//! anchor is whatever point the caller passes, normally the pelvis joint.
//! Pass `pelvis + trans2joint` to reproduce the reference exactly.)
//!
//! **Inference convention** (this crate's pipeline), [`CanonFrame::from_object`]:
//! at synthesis time the human is what we are looking for, so the frame can
//! only come from the object. The rule, which training data **must** use too
//! for models trained by this project:
//! - yaw: the object's first-frame body x-axis, projected onto the floor,
//!   becomes +x (if that axis is within ~0.6° of vertical, the body y-axis is
//!   used instead and becomes +y);
//! - shift: the object's first-frame centroid (mean of the moved mesh
//!   vertices, the same point BPS is centred on) lands at a fixed floor
//!   position, `(0, 0)` by default — z kept.
//!
//! For the released reference weights, which were trained with the human
//! convention, [`CanonFrame::from_object_placed`] puts the object centroid at
//! a chosen spot instead, e.g. `(0, -0.5)`: half a metre in front of a person
//! standing at the origin and facing −y, which is where a person starts an
//! interaction in most training windows; without it the model would be asked
//! for a person standing inside the object. The object's heading relative to
//! the person is then unknown and taken from the object's own axes as above.

use glam::{Quat, Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// Below this horizontal length an axis counts as vertical.
const MIN_HORIZONTAL: f32 = 0.01;

/// Horizontal distance the object centroid must travel from its first-frame
/// position before [`CanonHeading::Travel`] takes its heading from it, metres.
pub const TRAVEL_HEADING_M: f32 = 0.2;

/// Which direction of a window becomes canonical +x (models trained by this
/// project; the bundle says which rule its stage 1 was trained with).
///
/// - `ObjectAxes`: the object's first-frame body x-axis
///   ([`CanonFrame::from_object_placed`]). The object's axes are arbitrary
///   (a scanned mesh has no "front"), so the person can stand on any side in
///   this frame and stage 1 has to guess the side from the motion alone.
/// - `Travel`: the direction in which the object centroid first moves
///   [`TRAVEL_HEADING_M`] away from where it was on the window's first frame
///   ([`CanonFrame::from_object_travel`]); windows in which it never does
///   (tilting, turning on the spot, resting) fall back to the object axes.
///   People carry, push and drag along the direction of travel, so this frame
///   puts the person behind or ahead of the object, not on a random side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CanonHeading {
    /// The object's first-frame x-axis.
    #[default]
    ObjectAxes,
    /// The object's first horizontal travel in the window.
    Travel,
}

impl CanonHeading {
    /// `"object_axes"` or `"travel"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::ObjectAxes => "object_axes",
            Self::Travel => "travel",
        }
    }

    /// Parses [`Self::name`] (also accepts `object-axes`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "object_axes" | "object-axes" => Some(Self::ObjectAxes),
            "travel" => Some(Self::Travel),
            _ => None,
        }
    }
}

/// A canonical frame: `p_canonical = Rz(−yaw) · p_world − offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CanonFrame {
    /// Heading (radians, counter-clockwise about +z) of the reference
    /// direction in the world; it becomes +x in the canonical frame.
    pub yaw: f32,
    /// Shift applied after the rotation, canonical axes, metres; z is 0 for
    /// every frame built here (heights are kept).
    pub offset: Vec3,
}

/// A rigid transform about the vertical axis: `p ↦ rotation · p + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YawTransform {
    /// Rotation about +z.
    pub rotation: Quat,
    /// Translation applied after the rotation, metres.
    pub translation: Vec3,
}

impl CanonFrame {
    /// The world itself (yaw 0, no shift).
    pub const IDENTITY: Self = Self {
        yaw: 0.0,
        offset: Vec3::ZERO,
    };

    /// The reference convention from the first frame's root (pelvis) world
    /// position and global rotation.
    ///
    /// If the root x-axis is nearly vertical (a person lying on their side),
    /// the heading comes from the root z-axis instead (the body's forward
    /// in SMPL), turned +90° so that the result agrees with the x-axis rule
    /// on an upright body.
    pub fn from_root(root_position: Vec3, root_rotation: Quat) -> Self {
        let left = horizontal(root_rotation * Vec3::X);
        let yaw = if left.length() >= MIN_HORIZONTAL {
            left.to_angle()
        } else {
            // For an upright body facing -y (forward -y, left +x), the
            // forward axis turned +90° about z is the left axis.
            horizontal(root_rotation * Vec3::Z).perp().to_angle()
        };
        Self::anchored(yaw, root_position, Vec2::ZERO)
    }

    /// The inference convention: heading from the object's first-frame body
    /// axes, first-frame centroid at canonical `(0, 0)`. `rest_centroid` is
    /// the mean of the mesh vertices in the object frame.
    pub fn from_object(first_pose: (Quat, Vec3), rest_centroid: Vec3) -> Self {
        Self::from_object_placed(first_pose, rest_centroid, Vec2::ZERO)
    }

    /// As [`Self::from_object`], with the first-frame centroid landing at the
    /// canonical floor position `centroid_xy` instead of the origin.
    pub fn from_object_placed(
        first_pose: (Quat, Vec3),
        rest_centroid: Vec3,
        centroid_xy: Vec2,
    ) -> Self {
        let (rotation, translation) = first_pose;
        let x_axis = horizontal(rotation * Vec3::X);
        let yaw = if x_axis.length() >= MIN_HORIZONTAL {
            x_axis.to_angle()
        } else {
            // The y-axis becomes +y, i.e. its heading minus 90° becomes +x.
            horizontal(rotation * Vec3::Y).to_angle() - std::f32::consts::FRAC_PI_2
        };
        let centroid = rotation * rest_centroid + translation;
        Self::anchored(yaw, centroid, centroid_xy)
    }

    /// The canonical frame of a window under `heading`: `poses` are the
    /// window's object-to-world poses (first frame first), `rest_centroid`
    /// the mesh's vertex mean in the object frame; the first-frame centroid
    /// lands at `centroid_xy`.
    pub fn for_window(
        heading: CanonHeading,
        poses: &[(Quat, Vec3)],
        rest_centroid: Vec3,
        centroid_xy: Vec2,
    ) -> Option<Self> {
        let first = *poses.first()?;
        Some(match heading {
            CanonHeading::ObjectAxes => Self::from_object_placed(first, rest_centroid, centroid_xy),
            CanonHeading::Travel => Self::from_object_travel(poses, rest_centroid, centroid_xy),
        })
    }

    /// [`CanonHeading::Travel`]: the first horizontal displacement of the
    /// object centroid of at least [`TRAVEL_HEADING_M`] from its first-frame
    /// position becomes +x; without one, [`Self::from_object_placed`] on the
    /// first pose. `poses` must not be empty.
    pub fn from_object_travel(
        poses: &[(Quat, Vec3)],
        rest_centroid: Vec3,
        centroid_xy: Vec2,
    ) -> Self {
        let centroid = |(q, t): (Quat, Vec3)| q * rest_centroid + t;
        let start = centroid(poses[0]);
        let travel = poses.iter().skip(1).find_map(|&pose| {
            let d = horizontal(centroid(pose) - start);
            (d.length() >= TRAVEL_HEADING_M).then_some(d)
        });
        match travel {
            Some(d) => Self::anchored(d.to_angle(), start, centroid_xy),
            None => Self::from_object_placed(poses[0], rest_centroid, centroid_xy),
        }
    }

    /// The frame with heading `yaw` in which the world point `anchor` lands at
    /// canonical floor position `target_xy` (its height unchanged).
    pub fn anchored(yaw: f32, anchor: Vec3, target_xy: Vec2) -> Self {
        let rotated = Quat::from_rotation_z(-yaw) * anchor;
        Self {
            yaw,
            offset: Vec3::new(rotated.x - target_xy.x, rotated.y - target_xy.y, 0.0),
        }
    }

    /// World → canonical.
    pub fn to_canonical(&self) -> YawTransform {
        YawTransform {
            rotation: Quat::from_rotation_z(-self.yaw),
            translation: -self.offset,
        }
    }

    /// Canonical → world (the inverse of [`Self::to_canonical`]).
    pub fn to_world(&self) -> YawTransform {
        let rotation = Quat::from_rotation_z(self.yaw);
        YawTransform {
            rotation,
            translation: rotation * self.offset,
        }
    }
}

impl YawTransform {
    /// Moves a point.
    pub fn point(&self, p: Vec3) -> Vec3 {
        self.rotation * p + self.translation
    }

    /// Rotates a free vector (a velocity, a delta); no translation.
    pub fn vector(&self, v: Vec3) -> Vec3 {
        self.rotation * v
    }

    /// A global orientation (joint or object): `R_yaw · q`. Local joint
    /// rotations other than the root's are unchanged by a canonical frame.
    pub fn rotation(&self, q: Quat) -> Quat {
        (self.rotation * q).normalize()
    }

    /// An object-to-world pose `(rotation, translation)`: the moved object's
    /// vertices equal the moved vertices of the original pose.
    pub fn pose(&self, pose: (Quat, Vec3)) -> (Quat, Vec3) {
        (self.rotation(pose.0), self.point(pose.1))
    }

    /// Moves points in place (joint positions of any number of frames,
    /// flattened or not, object centroids, vertices).
    pub fn points_in_place(&self, points: &mut [Vec3]) {
        for p in points {
            *p = self.point(*p);
        }
    }

    /// Moves per-frame joint positions in place.
    pub fn joint_frames_in_place<const N: usize>(&self, frames: &mut [[Vec3; N]]) {
        self.points_in_place(frames.as_flattened_mut());
    }

    /// Rotates per-frame global joint rotations in place.
    pub fn rotation_frames_in_place<const N: usize>(&self, frames: &mut [[Quat; N]]) {
        for q in frames.as_flattened_mut() {
            *q = self.rotation(*q);
        }
    }

    /// Moves object poses in place.
    pub fn poses_in_place(&self, poses: &mut [(Quat, Vec3)]) {
        for pose in poses {
            *pose = self.pose(*pose);
        }
    }
}

/// The xy part of a vector.
fn horizontal(v: Vec3) -> Vec2 {
    Vec2::new(v.x, v.y)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slide(direction: Vec2, metres: f32, frames: usize, yaw: f32) -> Vec<(Quat, Vec3)> {
        (0..frames)
            .map(|t| {
                let s = metres * t as f32 / (frames - 1) as f32;
                (
                    Quat::from_rotation_z(yaw),
                    Vec3::new(1.0 + direction.x * s, -2.0 + direction.y * s, 0.3),
                )
            })
            .collect()
    }

    #[test]
    fn travel_heading_points_along_the_first_displacement() {
        let dir = Vec2::new(-0.6, 0.8);
        let poses = slide(dir, 1.0, 60, 2.5);
        let centroid = Vec3::new(0.1, 0.0, 0.2);
        let frame =
            CanonFrame::for_window(CanonHeading::Travel, &poses, centroid, Vec2::ZERO).unwrap();
        let to = frame.to_canonical();
        let first = to.point(poses[0].0 * centroid + poses[0].1);
        let last = to.point(poses[59].0 * centroid + poses[59].1);
        // First centroid at the origin, travel along +x, heights kept.
        assert!(first.truncate().length() < 1e-5, "{first}");
        assert!((last.x - 1.0).abs() < 1e-4 && last.y.abs() < 1e-4, "{last}");
        assert!((last.z - first.z).abs() < 1e-6);
        // The object's own yaw plays no part.
        let turned = slide(dir, 1.0, 60, -1.0);
        let other =
            CanonFrame::for_window(CanonHeading::Travel, &turned, centroid, Vec2::ZERO).unwrap();
        let a = frame.yaw.rem_euclid(std::f32::consts::TAU);
        let b = other.yaw.rem_euclid(std::f32::consts::TAU);
        assert!((a - b).abs() < 1e-4, "{a} vs {b}");
    }

    #[test]
    fn travel_heading_falls_back_to_the_object_axes_when_nothing_travels() {
        let poses = slide(Vec2::X, 0.15, 60, 0.7);
        let centroid = Vec3::ZERO;
        let travel =
            CanonFrame::for_window(CanonHeading::Travel, &poses, centroid, Vec2::ZERO).unwrap();
        let axes = CanonFrame::from_object(poses[0], centroid);
        assert_eq!(travel, axes);
        assert!((axes.yaw - 0.7).abs() < 1e-5);
        assert!(CanonFrame::for_window(CanonHeading::Travel, &[], centroid, Vec2::ZERO).is_none());
    }

    #[test]
    fn heading_names_round_trip() {
        for h in [CanonHeading::ObjectAxes, CanonHeading::Travel] {
            assert_eq!(CanonHeading::from_name(h.name()), Some(h));
            let json = serde_json::to_string(&h).unwrap();
            assert_eq!(json, format!("\"{}\"", h.name()));
        }
        assert_eq!(CanonHeading::from_name("sideways"), None);
    }
}
