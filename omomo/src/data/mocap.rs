//! Real mocap retargeted to joints24: BVH clips (CMU, assimp) become
//! heading-relative pose clips with root velocity, turn rate and foot
//! contacts, the database the gait synthesiser ([`super::gait`]) matches
//! against.
//!
//! Retargeting is position based and size independent: for each joints24
//! joint the global rotation is the one that points its rest bone along the
//! source bone (pelvis and chest additionally align their left–right axis,
//! limbs take the smallest swing from their parent, so twist is inherited).
//! FK of those rotations on *our* skeleton then gives joints24 positions with
//! our proportions. Heights and velocities are stored in units of leg length
//! so that one clip drives every body size.

use glam::{Quat, Vec2, Vec3};
use motion_format::{ROTATED_JOINT_COUNT, Skeleton};

use super::DataError;
use super::kin::{align_frames, facing_yaw, heading, swing, wrap_angle};

/// A source motion: named joints with z-up world positions per frame (any
/// length unit; only ratios are used).
#[derive(Debug, Clone, PartialEq)]
pub struct SourceMotion {
    /// Clip name (file stem), for reports.
    pub name: String,
    /// Frames per second of `frames`.
    pub fps: f32,
    /// Joint names, in the order of each frame's positions.
    pub joint_names: Vec<String>,
    /// World positions per frame, z up.
    pub frames: Vec<Vec<Vec3>>,
}

/// One retargeted frame, expressed in the clip's heading frame (the body's
/// smoothed facing direction turned to the rest facing, −y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapFrame {
    /// Global joint rotations with the heading removed: world rotation is
    /// `heading(yaw) * local[j]`.
    pub local: [Quat; ROTATED_JOINT_COUNT],
    /// Pelvis height above the floor, in leg lengths.
    pub height: f32,
    /// Planar root velocity `(forward, left)`, leg lengths per second.
    pub velocity: Vec2,
    /// Turn rate of the heading, rad/s (positive = counter-clockwise).
    pub yaw_rate: f32,
    /// Whether the left and right foot are planted.
    pub contact: [bool; 2],
    /// Left and right ankle relative to the pelvis, heading frame (rest
    /// facing), leg lengths.
    pub feet: [Vec3; 2],
}

/// A retargeted clip at 30 fps.
#[derive(Debug, Clone, PartialEq)]
pub struct MocapClip {
    /// Source name plus a suffix for derived clips (`~mirror`, `~reverse`).
    pub name: String,
    /// Frames at 30 fps.
    pub frames: Vec<MocapFrame>,
}

/// Output rate of retargeted clips.
pub const MOCAP_FPS: f32 = 30.0;

/// Source joint indices needed for retargeting.
struct Roles {
    hips: usize,
    hip: [usize; 2],
    knee: [usize; 2],
    ankle: [usize; 2],
    toe: [usize; 2],
    chest: usize,
    neck: usize,
    head: usize,
    collar: [usize; 2],
    shoulder: [usize; 2],
    elbow: [usize; 2],
    wrist: [usize; 2],
    hand: [Option<usize>; 2],
}

fn find(names: &[String], candidates: &[&str]) -> Option<usize> {
    candidates
        .iter()
        .find_map(|c| names.iter().position(|n| n.eq_ignore_ascii_case(c)))
}

impl Roles {
    fn resolve(src: &SourceMotion) -> Result<Self, DataError> {
        let names = &src.joint_names;
        let need = |role: &'static str, candidates: &[&str]| {
            find(names, candidates).ok_or_else(|| DataError::MocapJointMissing {
                clip: src.name.clone(),
                role,
                candidates: candidates.join("|"),
            })
        };
        // CMU/MotionBuilder names its collar "LeftShoulder" and its upper arm
        // "LeftArm"; the 3ds Max and assimp skeletons call them
        // "LeftCollar" and "LeftShoulder".
        let mb = find(names, &["LeftArm"]).is_some();
        let side = |l: &'static str, r: &'static str| -> Result<[usize; 2], DataError> {
            Ok([need(l, &[l])?, need(r, &[r])?])
        };
        let (collar, shoulder, elbow, wrist, hand) = if mb {
            (
                side("LeftShoulder", "RightShoulder")?,
                side("LeftArm", "RightArm")?,
                side("LeftForeArm", "RightForeArm")?,
                side("LeftHand", "RightHand")?,
                [
                    find(names, &["LeftFingerBase"]),
                    find(names, &["RightFingerBase"]),
                ],
            )
        } else {
            (
                side("LeftCollar", "RightCollar")?,
                side("LeftShoulder", "RightShoulder")?,
                side("LeftElbow", "RightElbow")?,
                side("LeftWrist", "RightWrist")?,
                [
                    find(names, &["lhand", "LeftHand"]),
                    find(names, &["rhand", "RightHand"]),
                ],
            )
        };
        Ok(Self {
            hips: need("hips", &["Hips", "Hip", "pelvis"])?,
            hip: [
                need("left hip", &["LeftUpLeg", "LeftHip", "LeftThigh"])?,
                need("right hip", &["RightUpLeg", "RightHip", "RightThigh"])?,
            ],
            knee: [
                need("left knee", &["LeftLeg", "LeftKnee", "LeftShin"])?,
                need("right knee", &["RightLeg", "RightKnee", "RightShin"])?,
            ],
            ankle: [
                need("left ankle", &["LeftFoot", "LeftAnkle"])?,
                need("right ankle", &["RightFoot", "RightAnkle"])?,
            ],
            toe: [
                need("left toe", &["LeftToeBase", "LeftToe", "LeftToes"])?,
                need("right toe", &["RightToeBase", "RightToe", "RightToes"])?,
            ],
            chest: need("chest", &["Spine1", "Chest2", "Chest", "Spine"])?,
            neck: need("neck", &["lowerneck", "Neck"])?,
            head: need("head", &["Head"])?,
            collar,
            shoulder,
            elbow,
            wrist,
            hand,
        })
    }
}

/// Linear resampling of the source positions to `MOCAP_FPS`.
fn resample(src: &SourceMotion) -> Vec<Vec<Vec3>> {
    let n = src.frames.len();
    if n == 0 || src.fps.is_nan() || src.fps <= 0.0 {
        return Vec::new();
    }
    let duration = (n - 1) as f32 / src.fps;
    let out_n = (duration * MOCAP_FPS).floor() as usize + 1;
    (0..out_n)
        .map(|k| {
            let s = k as f32 / MOCAP_FPS * src.fps;
            let i = (s.floor() as usize).min(n - 1);
            let j = (i + 1).min(n - 1);
            let w = s - i as f32;
            src.frames[i]
                .iter()
                .zip(&src.frames[j])
                .map(|(a, b)| a.lerp(*b, w))
                .collect()
        })
        .collect()
}

/// Global joints24 rotations whose bones point along the source bones.
fn frame_rotations(sk: &Skeleton, r: &Roles, p: &[Vec3]) -> [Quat; ROTATED_JOINT_COUNT] {
    let off = &sk.rest_offsets;
    let mut g = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
    let up_src = p[r.chest] - p[r.hips];
    let left_src = p[r.hip[0]] - p[r.hip[1]];
    g[0] =
        align_frames(off[3] + off[6], off[1] - off[2], up_src, left_src).unwrap_or(Quat::IDENTITY);
    let shoulders_src = p[r.shoulder[0]] - p[r.shoulder[1]];
    let chest_up_src = p[r.neck] - p[r.chest];
    let shoulders_rest = (off[13] + off[16]) - (off[14] + off[17]);
    let g9 = align_frames(off[12], shoulders_rest, chest_up_src, shoulders_src).unwrap_or(g[0]);
    // Lower spine: interpolate the twist, point along the hips→chest line.
    for (j, child, k) in [(3_usize, 6_usize, 1.0 / 3.0), (6, 9, 2.0 / 3.0)] {
        let base = g[0].slerp(g9, k);
        g[j] = (swing(base * off[child], up_src) * base).normalize();
    }
    g[9] = g9;
    let limb =
        |g: &mut [Quat; ROTATED_JOINT_COUNT], j: usize, parent: usize, child: usize, dir: Vec3| {
            g[j] = (swing(g[parent] * off[child], dir) * g[parent]).normalize();
        };
    limb(&mut g, 12, 9, 15, p[r.head] - p[r.neck]);
    g[15] = g[12];
    for s in 0..2 {
        let (hip, knee, ankle, foot) = [(1, 4, 7, 10), (2, 5, 8, 11)][s];
        limb(&mut g, hip, 0, knee, p[r.knee[s]] - p[r.hip[s]]);
        limb(&mut g, knee, hip, ankle, p[r.ankle[s]] - p[r.knee[s]]);
        limb(&mut g, ankle, knee, foot, p[r.toe[s]] - p[r.ankle[s]]);
        g[foot] = g[ankle];
        let (collar, shoulder, elbow, wrist) = [(13, 16, 18, 20), (14, 17, 19, 21)][s];
        let collar_dir = p[r.shoulder[s]] - p[r.collar[s]];
        if collar_dir.length() > 1e-3 * up_src.length() {
            limb(&mut g, collar, 9, shoulder, collar_dir);
        } else {
            g[collar] = g[9];
        }
        limb(
            &mut g,
            shoulder,
            collar,
            elbow,
            p[r.elbow[s]] - p[r.shoulder[s]],
        );
        limb(
            &mut g,
            elbow,
            shoulder,
            wrist,
            p[r.wrist[s]] - p[r.elbow[s]],
        );
        let hand_dir = r.hand[s]
            .map(|h| p[h] - p[r.wrist[s]])
            .filter(|d| d.length() > 1e-6)
            .unwrap_or(p[r.wrist[s]] - p[r.elbow[s]]);
        limb(&mut g, wrist, elbow, 22 + s, hand_dir);
    }
    g
}

fn moving_average(values: &[f32], half: usize) -> Vec<f32> {
    (0..values.len())
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(values.len());
            values[lo..hi].iter().sum::<f32>() / (hi - lo) as f32
        })
        .collect()
}

fn percentile(mut v: Vec<f32>, q: f32) -> f32 {
    v.sort_by(f32::total_cmp);
    v.get(((v.len() as f32 - 1.0) * q).round() as usize)
        .copied()
        .unwrap_or(0.0)
}

/// Retargets one source motion. Frames where the body is not upright on
/// the floor (climbing, hanging, lying) or a hand is raised are dropped;
/// each remaining run of at least one second becomes one clip.
pub fn retarget(src: &SourceMotion, skeleton: &Skeleton) -> Result<Vec<MocapClip>, DataError> {
    let roles = Roles::resolve(src)?;
    let frames = resample(src);
    if frames.len() < 2 {
        return Ok(Vec::new());
    }
    let n = frames.len();
    let leg_src = frames
        .iter()
        .map(|p| {
            (0..2)
                .map(|s| {
                    (p[roles.knee[s]] - p[roles.hip[s]]).length()
                        + (p[roles.ankle[s]] - p[roles.knee[s]]).length()
                })
                .sum::<f32>()
                / 2.0
        })
        .sum::<f32>()
        / n as f32;
    if leg_src.is_nan() || leg_src <= 0.0 {
        return Err(DataError::MocapDegenerate {
            clip: src.name.clone(),
            reason: "zero leg length",
        });
    }
    let toe_z: Vec<f32> = frames
        .iter()
        .map(|p| p[roles.toe[0]].z.min(p[roles.toe[1]].z))
        .collect();
    let floor = percentile(toe_z.clone(), 0.05);
    let global: Vec<[Quat; ROTATED_JOINT_COUNT]> = frames
        .iter()
        .map(|p| frame_rotations(skeleton, &roles, p))
        .collect();
    // Unwrapped, smoothed facing.
    let mut yaw: Vec<f32> = global.iter().map(|g| facing_yaw(g[0])).collect();
    for i in 1..n {
        yaw[i] = yaw[i - 1] + wrap_angle(yaw[i] - yaw[i - 1]);
    }
    let yaw = moving_average(&yaw, 8);
    let heights: Vec<f32> = frames
        .iter()
        .map(|p| (p[roles.hips].z - floor) / leg_src)
        .collect();
    let standing = percentile(heights.clone(), 0.6);
    let mut out_frames = Vec::with_capacity(n);
    let mut valid = Vec::with_capacity(n);
    for i in 0..n {
        let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
        let dt = (b - a).max(1) as f32 / MOCAP_FPS;
        let d = frames[b][roles.hips] - frames[a][roles.hips];
        let planar = Quat::from_rotation_z(-yaw[i]) * Vec3::new(d.x, d.y, 0.0) / (dt * leg_src);
        let h = heading(yaw[i]).inverse();
        let contact = [0, 1].map(|s| {
            let toe = |k: usize| frames[k][roles.toe[s]];
            let speed = (toe(b) - toe(a)).truncate().length() / (dt * leg_src);
            (toe(i).z - floor) / leg_src < 0.09 && speed < 0.6
        });
        let pelvis = frames[i][roles.hips];
        out_frames.push(MocapFrame {
            local: global[i].map(|q| (h * q).normalize()),
            height: heights[i],
            velocity: Vec2::new(planar.x, planar.y),
            yaw_rate: (yaw[b] - yaw[a]) / dt,
            contact,
            feet: [0, 1].map(|s| h * (frames[i][roles.ankle[s]] - pelvis) / leg_src),
        });
        let low_foot = toe_z[i] - floor < 0.15 * leg_src;
        // Free arms only: gestures with a hand near or above the shoulder
        // (the subject-131 clips are stylised) would be copied into every
        // approach and walk-away.
        let arms_low = (0..2)
            .all(|s| frames[i][roles.wrist[s]].z < frames[i][roles.shoulder[s]].z - 0.25 * leg_src);
        valid.push(
            low_foot && arms_low && heights[i] > 0.85 * standing && heights[i] < 1.12 * standing,
        );
    }
    let mut clips = Vec::new();
    let mut start = 0;
    while start < n {
        if !valid[start] {
            start += 1;
            continue;
        }
        let mut end = start;
        while end < n && valid[end] {
            end += 1;
        }
        if end - start >= MOCAP_FPS as usize {
            clips.push(MocapClip {
                name: format!("{}[{}..{}]", src.name, start, end),
                frames: out_frames[start..end].to_vec(),
            });
        }
        start = end;
    }
    Ok(clips)
}

const MIRROR_PAIRS: [(usize, usize); 8] = [
    (1, 2),
    (4, 5),
    (7, 8),
    (10, 11),
    (13, 14),
    (16, 17),
    (18, 19),
    (20, 21),
];

/// The clip reflected through the body's sagittal plane (left ↔ right).
pub fn mirrored(clip: &MocapClip) -> MocapClip {
    let m = |q: Quat| Quat::from_xyzw(q.x, -q.y, -q.z, q.w);
    let frames = clip
        .frames
        .iter()
        .map(|f| {
            let mut local = f.local.map(m);
            for (a, b) in MIRROR_PAIRS {
                local.swap(a, b);
            }
            let flip = |v: Vec3| Vec3::new(-v.x, v.y, v.z);
            MocapFrame {
                local,
                height: f.height,
                velocity: Vec2::new(f.velocity.x, -f.velocity.y),
                yaw_rate: -f.yaw_rate,
                contact: [f.contact[1], f.contact[0]],
                feet: [flip(f.feet[1]), flip(f.feet[0])],
            }
        })
        .collect();
    MocapClip {
        name: format!("{}~mirror", clip.name),
        frames,
    }
}

/// The clip played backwards (walking forwards becomes walking backwards).
pub fn reversed(clip: &MocapClip) -> MocapClip {
    let frames = clip
        .frames
        .iter()
        .rev()
        .map(|f| MocapFrame {
            velocity: -f.velocity,
            yaw_rate: -f.yaw_rate,
            ..*f
        })
        .collect();
    MocapClip {
        name: format!("{}~reverse", clip.name),
        frames,
    }
}

/// Every clip plus its mirror, and the reversed versions of both.
pub fn augment(clips: &[MocapClip]) -> Vec<MocapClip> {
    let mut out = Vec::with_capacity(clips.len() * 4);
    for c in clips {
        let m = mirrored(c);
        out.push(reversed(c));
        out.push(reversed(&m));
        out.push(c.clone());
        out.push(m);
    }
    out
}
