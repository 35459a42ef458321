//! Motion matching: turns a planned root path (planar position and facing
//! per frame) into a sequence of retargeted mocap poses.
//!
//! Every few frames the database frame whose root velocity now and 1/3 s
//! and 2/3 s ahead, turn rate and foot placement best match the plan is
//! chosen; playback is time-warped so the clip's speed matches the plan
//! (stride stays the clip's own, cadence changes), and jumps are
//! cross-faded. Feet are planted afterwards by the animator.

use glam::{Quat, Vec2, Vec3};
use motion_format::ROTATED_JOINT_COUNT;

use super::mocap::{MocapClip, MocapFrame};

/// How often (frames) the matcher searches for a better clip position.
const SEARCH_EVERY: usize = 10;
/// Feature offsets into the future, frames.
const FUTURE: [usize; 3] = [0, 10, 20];
/// Cross-fade length, frames.
const BLEND: usize = 8;

/// The matched pose of one output frame, in the heading frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitFrame {
    /// Heading-frame global rotations (see [`MocapFrame::local`]).
    pub local: [Quat; ROTATED_JOINT_COUNT],
    /// Pelvis height, leg lengths.
    pub height: f32,
    /// Foot contact flags of the played clip.
    pub contact: [bool; 2],
}

/// A searchable set of retargeted clips.
#[derive(Debug, Clone)]
pub struct MotionDatabase {
    clips: Vec<MocapClip>,
    /// (clip, frame) of every frame that has the whole feature window.
    entries: Vec<(usize, usize)>,
}

#[derive(Debug, Clone, Copy)]
struct Cursor {
    clip: usize,
    pos: f32,
}

fn lerp_frame(a: &MocapFrame, b: &MocapFrame, w: f32) -> GaitFrame {
    let as_gait = |f: &MocapFrame| GaitFrame {
        local: f.local,
        height: f.height,
        contact: f.contact,
    };
    blend(&as_gait(a), &as_gait(b), w)
}

fn blend(a: &GaitFrame, b: &GaitFrame, w: f32) -> GaitFrame {
    GaitFrame {
        local: std::array::from_fn(|j| a.local[j].slerp(b.local[j], w).normalize()),
        height: a.height + (b.height - a.height) * w,
        contact: if w < 0.5 { a.contact } else { b.contact },
    }
}

impl MotionDatabase {
    /// A database over `clips` (at least one clip longer than the feature
    /// window, or [`Self::is_empty`] is true).
    pub fn new(clips: Vec<MocapClip>) -> Self {
        let horizon = FUTURE[FUTURE.len() - 1] + 2;
        let entries = clips
            .iter()
            .enumerate()
            .flat_map(|(c, clip)| {
                (0..clip.frames.len().saturating_sub(horizon)).map(move |i| (c, i))
            })
            .collect();
        Self { clips, entries }
    }

    /// Whether there is nothing to match against.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Number of matchable frames.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// The clips.
    pub fn clips(&self) -> &[MocapClip] {
        &self.clips
    }

    fn sample(&self, c: Cursor) -> GaitFrame {
        let frames = &self.clips[c.clip].frames;
        let i = (c.pos.floor().max(0.0) as usize).min(frames.len() - 1);
        let j = (i + 1).min(frames.len() - 1);
        lerp_frame(&frames[i], &frames[j], c.pos - i as f32)
    }

    fn velocity_at(&self, c: Cursor) -> Vec2 {
        let frames = &self.clips[c.clip].frames;
        frames[(c.pos as usize).min(frames.len() - 1)].velocity
    }

    fn cost(
        &self,
        (c, i): (usize, usize),
        desired: &[Vec2; 3],
        turn: f32,
        feet: Option<&[Vec3; 2]>,
    ) -> f32 {
        let f = &self.clips[c].frames;
        let mut cost = 0.0;
        for (k, off) in FUTURE.iter().enumerate() {
            let w = [1.0, 0.8, 0.6][k];
            cost += w * (f[i + off].velocity - desired[k]).length_squared();
        }
        cost += 0.05 * (f[i].yaw_rate - turn).powi(2);
        if let Some(feet) = feet {
            cost += 2.0
                * ((f[i].feet[0] - feet[0]).length_squared()
                    + (f[i].feet[1] - feet[1]).length_squared());
        }
        cost
    }

    fn best(&self, desired: &[Vec2; 3], turn: f32, feet: Option<&[Vec3; 2]>) -> Cursor {
        let mut best = (f32::INFINITY, (0, 0));
        for &e in &self.entries {
            let c = self.cost(e, desired, turn, feet);
            if c < best.0 {
                best = (c, e);
            }
        }
        Cursor {
            clip: best.1.0,
            pos: best.1.1 as f32,
        }
    }

    /// Poses for a root path: `velocity[t]` is the planned planar velocity
    /// `(forward, left)` in leg lengths per second in the body's heading
    /// frame, `turn[t]` the planned turn rate in rad/s. Returns one frame per
    /// input frame; empty when the database is empty.
    pub fn synthesize(&self, velocity: &[Vec2], turn: &[f32]) -> Vec<GaitFrame> {
        let n = velocity.len();
        if self.is_empty() || n == 0 {
            return Vec::new();
        }
        let desired = |t: usize| FUTURE.map(|o| velocity[(t + o).min(n - 1)]);
        let mut cur = self.best(&desired(0), turn[0], None);
        let mut fading: Option<(Cursor, usize)> = None;
        let mut out = Vec::with_capacity(n);
        for t in 0..n {
            let len = self.clips[cur.clip].frames.len() as f32;
            let near_end = cur.pos + (FUTURE[2] + 3) as f32 >= len;
            if t > 0 && (t % SEARCH_EVERY == 0 || near_end) {
                let feet = {
                    let f = &self.clips[cur.clip].frames[(cur.pos as usize).min(len as usize - 1)];
                    f.feet
                };
                let cand = self.best(&desired(t), turn[t], Some(&feet));
                let same = cand.clip == cur.clip && (cand.pos - cur.pos).abs() < 4.0;
                if !same {
                    fading = Some((cur, 0));
                    cur = cand;
                }
            }
            let mut frame = self.sample(cur);
            if let Some((old, k)) = fading {
                let w = (k + 1) as f32 / (BLEND + 1) as f32;
                let w = w * w * (3.0 - 2.0 * w);
                frame = blend(&self.sample(old), &frame, w);
                fading = if k + 1 < BLEND {
                    let old_len = self.clips[old.clip].frames.len() as f32;
                    Some((
                        Cursor {
                            clip: old.clip,
                            pos: (old.pos + 1.0).min(old_len - 1.0),
                        },
                        k + 1,
                    ))
                } else {
                    None
                };
            }
            out.push(frame);
            // Time warp: match the clip's speed to the plan.
            let v_clip = self.velocity_at(cur).length();
            let v_plan = velocity[t].length();
            let rate = if v_clip > 0.2 && v_plan > 0.05 {
                (v_plan / v_clip).clamp(0.6, 1.7)
            } else {
                1.0
            };
            cur.pos = (cur.pos + rate).min(len - 1.0);
        }
        out
    }
}
