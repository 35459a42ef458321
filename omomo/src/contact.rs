//! Contact constraints on the stage-1 palms: decide per frame whether each
//! palm touches the object and, while it does, move it rigidly with the
//! object.
//!
//! Distances are from the palm joint (22 or 23) to the nearest object
//! **vertex**, like the reference. Everything here works on real frames
//! only: the reference also scans padded frames, where the zeroed object
//! transform drags attached palms to the origin; callers drop padding first.
//!
//! - [`ContactMode::Reference`] reproduces `process_hand_foot_contact_jpos`
//!   of `omomo_release`: each hand independently, at the **first** frame `t0`
//!   closer than 3 cm the palm is attached, and for every later frame,
//!   whatever the distance, it is placed at `v*(t) + R_t R_t0⁻¹ d` with `v*`
//!   the nearest vertex at `t0` and `d = p(t0) − v*(t0)`. Since
//!   `v*(t) = R_t v*_rest + t_t`, that is the palm's object-frame position at
//!   `t0`, `R_t0ᵀ (p(t0) − t_t0)`, carried rigidly: this module computes it in
//!   that form. Frame `t0` itself is unchanged; contact is never released.
//!   Labels are "attached" from `t0` on.
//! - [`ContactMode::Hysteresis`] (the default) holds the object only while it
//!   moves (unless `static_contacts`), labels contact per frame with
//!   hysteresis (enter below `enter_distance`, leave above `exit_distance`),
//!   closes gaps shorter than `min_gap_frames`, drops contacts shorter than
//!   `min_contact_frames`, and attaches the palm rigidly for each remaining
//!   span: its object-frame position is fixed for the span, at the mean
//!   object-frame position of the prediction over the span (the first frame
//!   under 3 cm is usually still part of the reach, so anchoring there, as
//!   the reference does, freezes the palm short of the grip), moved onto the
//!   nearest mesh vertex (`snap_to_surface`) so that a held palm touches the
//!   object (or, with `travel_hold`, for an object carried across the room,
//!   onto the vertex nearest a neutral two-handed hold behind it, where the
//!   prediction's own grip point is least reliable). A moving object is held
//!   by someone: while the object moves
//!   (faster than `moving_speed` or `moving_turn_rate`, from
//!   `moving_margin_frames` before the motion to `release_margin_frames`
//!   after it), a palm within `moving_reach` of it counts as in
//!   contact even when the prediction stops short of the surface, and when
//!   neither palm is that close the nearer one holds it
//!   (`moving_held_by_nearer`). Around each
//!   span the correction (carried minus free position) is blended in before
//!   the onset and decays after the release with a smoothstep, over at least
//!   `blend_frames` and longer when needed to keep its change below
//!   `max_blend_step` per frame; the palm thus never jumps, and outside the
//!   blends it follows the prediction exactly, except that a palm which
//!   holds nothing is pushed out to `clearance` from the object (eased over
//!   a few frames), so a hand is near the surface exactly when it holds it,
//!   and, where the object travels, moved by `free_stance` towards where it
//!   would hang at the side of a person standing behind the object relative
//!   to its travel. Nothing in a pose log says where the person is while
//!   they hold nothing; stage 1 trained on a few object families guesses
//!   poorly on others; on the validation split, halfway between its guess
//!   and the stance erred least (see the model card).
//! - [`ContactMode::Off`] leaves the palms alone; labels are the plain
//!   per-frame test `distance < 3 cm`.

use glam::{Mat3, Quat, Vec3};
use motion_format::HandContact;

use crate::bps::tree::NearestTree;

/// Palm–vertex distance below which the reference attaches a palm, metres.
pub const REFERENCE_CONTACT_DISTANCE: f32 = 0.03;

/// Horizontal travel of the object over a contact span from which
/// [`HysteresisConfig::travel_hold`] applies, metres.
pub const TRAVEL_HOLD_M: f32 = 0.2;

/// Frames over which [`HysteresisConfig::clearance`] pushes ease in and out.
const CLEARANCE_EASE: usize = 6;
/// Frames over which [`HysteresisConfig::free_stance`] fades out towards a
/// hold, so the palm reaches for the object instead of jumping to it.
pub const FREE_STANCE_EASE: usize = 24;
/// Where a free palm hangs, in the frame of a person facing +x standing at
/// the origin: forward, to its side, height (metres).
const HANGING_PALM: Vec3 = Vec3::new(0.05, 0.2, 0.8);
/// How far behind the object's outline the person stands, metres.
const STANCE_GAP: f32 = 0.3;
/// Step and most steps of the clearance push along its ray, metres.
const CLEARANCE_STEP: f32 = 0.01;
const CLEARANCE_MAX_STEPS: usize = 150;

/// Errors of contact processing.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ContactError {
    /// The object mesh has no vertices.
    #[error("object mesh has no vertices")]
    EmptyMesh,
    /// A mesh vertex is NaN or infinite.
    #[error("object mesh vertex {index} is not finite: {vertex:?}")]
    NonFiniteVertex {
        /// Vertex index.
        index: usize,
        /// Its value.
        vertex: [f32; 3],
    },
    /// The mesh has more vertices than the tree can index.
    #[error("object mesh has {count} vertices, more than the {max} supported")]
    TooManyVertices {
        /// Vertex count of the mesh.
        count: usize,
        /// The largest supported count.
        max: usize,
    },
    /// The per-frame inputs differ in length.
    #[error("frame counts differ: {poses} object poses, {left} left palms, {right} right palms")]
    LengthMismatch {
        /// Object poses given.
        poses: usize,
        /// Left palm positions given.
        left: usize,
        /// Right palm positions given.
        right: usize,
    },
    /// An object pose is not a finite rigid transform.
    #[error("object pose of frame {frame} is not finite or has a zero rotation")]
    InvalidPose {
        /// Frame index.
        frame: usize,
    },
    /// A palm position is NaN or infinite.
    #[error("{hand} palm position of frame {frame} is not finite")]
    NonFinitePalm {
        /// "left" or "right".
        hand: &'static str,
        /// Frame index.
        frame: usize,
    },
    /// The hysteresis settings are inconsistent.
    #[error("invalid contact settings: {reason}")]
    InvalidConfig {
        /// What is wrong.
        reason: &'static str,
    },
}

/// Settings of [`ContactMode::Hysteresis`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HysteresisConfig {
    /// A free palm closer than this enters contact, metres.
    pub enter_distance: f32,
    /// A palm in contact farther than this leaves it, metres (≥ enter).
    pub exit_distance: f32,
    /// Contacts shorter than this many frames are dropped.
    pub min_contact_frames: usize,
    /// Gaps shorter than this many frames between two contacts are closed.
    pub min_gap_frames: usize,
    /// Shortest ease into a contact and out of it, frames.
    pub blend_frames: usize,
    /// Largest change of the correction between two frames while easing,
    /// metres; lengthens the ease when the gap is large.
    pub max_blend_step: f32,
    /// While the object moves, a palm closer than this holds it, metres
    /// (0 turns the rule off).
    pub moving_reach: f32,
    /// The object moves when its vertex centroid travels faster
    /// than this, metres per second...
    pub moving_speed: f32,
    /// ...or turns faster than this, radians per second.
    pub moving_turn_rate: f32,
    /// While the object moves and neither palm is within `moving_reach`,
    /// the nearer palm holds it anyway: nothing moves a real object but
    /// the person (the pose log comes from a phone strapped to it).
    pub moving_held_by_nearer: bool,
    /// Frames before motion that still count as moving (the grip comes
    /// before the lift).
    pub moving_margin_frames: usize,
    /// Frames after motion that still count as moving (the hand lets go
    /// after the set-down, sooner than it took hold before the lift: in the
    /// training data the median lead is 11 frames and the median lag 8; on
    /// its windows 12 before and 9 after scored contact F1 0.671 against
    /// 0.669 with 12 on both sides).
    pub release_margin_frames: usize,
    /// Frame rate of the poses, frames per second.
    pub frame_rate: f32,
    /// Move each held point onto the nearest mesh vertex.
    pub snap_to_surface: bool,
    /// Whether a palm may also hold a resting object (enter below
    /// `enter_distance` while nothing moves). Off by default: a pose log
    /// cannot tell a hand resting on a still object from one hovering
    /// next to it, and on held-out data these contacts were mostly false
    /// (see the model card).
    pub static_contacts: bool,
    /// Where a palm holds an object that travels at least [`TRAVEL_HOLD_M`]
    /// over the contact span: `true`, at the vertex nearest a neutral
    /// two-handed hold of a person walking behind it (the no-learning
    /// animator's rule); `false`, at the vertex nearest the predicted palm.
    /// The default is `true`: on the validation split it lowered hand error
    /// and collisions at equal contact F1 (see the model card).
    pub travel_hold: bool,
    /// A palm that does not hold the object keeps at least this far from
    /// its vertices, metres (0 turns the rule off): it is pushed out from
    /// the object's centre, so a hand that hovers on the surface without
    /// holding it does not look (or count) as touching.
    pub clearance: f32,
    /// How far (0 = not at all, 1 = entirely) a palm that holds nothing is
    /// moved towards where it would hang at the side of a person standing
    /// behind the object relative to its travel (the rule the no-learning
    /// animator stands by; [`FREE_STANCE_EASE`] frames of ease next to each
    /// hold). Only where the object's centre travels somewhere in the
    /// window (0.1 m within 10 frames, after a ±7-frame smoothing):
    /// otherwise nothing says which side the person is on.
    pub free_stance: f32,
}

impl Default for HysteresisConfig {
    fn default() -> Self {
        Self {
            enter_distance: REFERENCE_CONTACT_DISTANCE,
            exit_distance: 0.06,
            min_contact_frames: 5,
            min_gap_frames: 4,
            blend_frames: 6,
            max_blend_step: 0.025,
            moving_reach: 0.6,
            moving_speed: 0.05,
            moving_turn_rate: 0.2,
            moving_held_by_nearer: true,
            moving_margin_frames: 12,
            release_margin_frames: 9,
            frame_rate: 30.0,
            snap_to_surface: true,
            static_contacts: false,
            travel_hold: true,
            clearance: 0.08,
            free_stance: 0.5,
        }
    }
}

impl HysteresisConfig {
    fn validate(&self) -> Result<(), ContactError> {
        let reason = if !(self.enter_distance.is_finite() && self.enter_distance > 0.0) {
            "enter_distance must be a positive number"
        } else if !(self.exit_distance.is_finite() && self.exit_distance >= self.enter_distance) {
            "exit_distance must be at least enter_distance"
        } else if !(self.max_blend_step.is_finite() && self.max_blend_step > 0.0) {
            "max_blend_step must be a positive number"
        } else if !(self.moving_reach.is_finite() && self.moving_reach >= 0.0) {
            "moving_reach must be zero or a positive number"
        } else if !(self.moving_speed.is_finite()
            && self.moving_speed > 0.0
            && self.moving_turn_rate.is_finite()
            && self.moving_turn_rate > 0.0)
        {
            "moving_speed and moving_turn_rate must be positive numbers"
        } else if !(self.frame_rate.is_finite() && self.frame_rate > 0.0) {
            "frame_rate must be a positive number"
        } else if !(0.0..=1.0).contains(&self.free_stance) {
            "free_stance must be between 0 and 1"
        } else {
            return Ok(());
        };
        Err(ContactError::InvalidConfig { reason })
    }
}

/// How palms are constrained to the object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactMode {
    /// The released code: attach at the first contact, never release.
    Reference,
    /// Per-frame contact with hysteresis, release and smooth blending.
    Hysteresis(HysteresisConfig),
    /// No constraint.
    Off,
}

impl Default for ContactMode {
    fn default() -> Self {
        Self::Hysteresis(HysteresisConfig::default())
    }
}

/// Corrected palms and contact labels of one sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactResult {
    /// Left palm (joint 22) per frame, metres.
    pub left: Vec<Vec3>,
    /// Right palm (joint 23) per frame, metres.
    pub right: Vec<Vec3>,
    /// Labels per frame.
    pub contacts: Vec<HandContact>,
    /// Distance of the *input* left palm to the nearest vertex, per frame.
    pub left_distance: Vec<f32>,
    /// Distance of the *input* right palm to the nearest vertex, per frame.
    pub right_distance: Vec<f32>,
    /// Frames in which the object moves (hysteresis mode; empty otherwise).
    pub object_moving: Vec<bool>,
}

impl ContactResult {
    /// How far the *input* palms are from holding a moving object: the mean
    /// over frames in which the object moves (every frame if none is flagged)
    /// of both palms' distances to the surface, each capped at 1 m. A person
    /// who moves an object has a hand on it, so lower is more plausible.
    pub fn hold_cost(&self) -> f32 {
        let (mut sum, mut count) = (0.0f32, 0usize);
        for (t, (l, r)) in self
            .left_distance
            .iter()
            .zip(&self.right_distance)
            .enumerate()
        {
            if self.object_moving.is_empty() || self.object_moving[t] {
                sum += l.min(1.0) + r.min(1.0);
                count += 1;
            }
        }
        if count == 0 { 0.0 } else { sum / count as f32 }
    }
}

/// Contact processing against one rigid object mesh (the nearest-vertex tree
/// is built once and reused for every sequence).
#[derive(Debug)]
pub struct ContactSolver {
    vertices: Vec<Vec3>,
    /// Vertex centroid, object frame.
    centre: Vec3,
    /// Largest horizontal distance of a vertex from `centre` (≤ 0.6 m).
    radius: f32,
    tree: NearestTree,
}

/// One object pose as a matrix and translation.
#[derive(Debug, Clone, Copy)]
struct Rigid {
    rotation: Mat3,
    translation: Vec3,
}

impl Rigid {
    fn world_point(self, p: Vec3) -> Vec3 {
        self.rotation * p + self.translation
    }
    fn object_point(self, p: Vec3) -> Vec3 {
        self.rotation.transpose() * (p - self.translation)
    }
}

impl ContactSolver {
    /// A solver for the mesh with these rest vertices (object frame).
    pub fn new(rest_vertices: &[Vec3]) -> Result<Self, ContactError> {
        if rest_vertices.is_empty() {
            return Err(ContactError::EmptyMesh);
        }
        if rest_vertices.len() > u32::MAX as usize {
            return Err(ContactError::TooManyVertices {
                count: rest_vertices.len(),
                max: u32::MAX as usize,
            });
        }
        if let Some((index, v)) = rest_vertices
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(ContactError::NonFiniteVertex {
                index,
                vertex: v.to_array(),
            });
        }
        let centre = rest_vertices.iter().copied().sum::<Vec3>() / rest_vertices.len() as f32;
        let radius = rest_vertices
            .iter()
            .map(|v| (*v - centre).truncate().length())
            .fold(0.0_f32, f32::max)
            .min(0.6);
        Ok(Self {
            centre,
            radius,
            vertices: rest_vertices.to_vec(),
            tree: NearestTree::new(rest_vertices),
        })
    }

    /// The mesh vertex nearest to an object-frame point.
    fn nearest_vertex(&self, q: Vec3) -> Vec3 {
        let nearest = self.tree.nearest(q, None);
        self.vertices[nearest.index as usize]
    }

    /// [`HysteresisConfig::travel_hold`]'s hold of one hand (`side` +1
    /// left, −1 right) over a contact span's poses, object frame, before
    /// the snap to the surface: a neutral two-handed hold of a person behind
    /// the object (10 cm behind its centre, 20 cm to that hand's side of the
    /// travel direction, 1 m high, at the span's first frame). `None` when
    /// the centre travels less than [`TRAVEL_HOLD_M`] horizontally.
    fn travel_hold(&self, span: &[Rigid], side: f32) -> Option<Vec3> {
        let centre = self.centre;
        let (first, last) = (span.first()?, span.last()?);
        let (a, b) = (first.world_point(centre), last.world_point(centre));
        let travel = (b - a).truncate();
        if travel.length() < TRAVEL_HOLD_M {
            return None;
        }
        let forward = travel.normalize();
        let left = glam::Vec2::new(-forward.y, forward.x);
        let neutral = (a.truncate() - 0.1 * forward + 0.2 * side * left).extend(1.0);
        Some(first.object_point(neutral))
    }

    /// [`HysteresisConfig::free_stance`]'s palms per frame (left, right;
    /// world): a person `radius + STANCE_GAP` behind the object's centre
    /// (smoothed over ±7 frames) facing along [`travel_headings`], arms
    /// hanging. `None` when the centre never travels.
    fn stance_palms(&self, poses: &[Rigid]) -> Option<Vec<[Vec3; 2]>> {
        use glam::Vec2;
        let n = poses.len();
        let centres: Vec<Vec2> = poses
            .iter()
            .map(|p| p.world_point(self.centre).truncate())
            .collect();
        let planar = box_mean(&centres, 7);
        let (first, headings) = travel_headings(&planar);
        let first = first?;
        Some(
            (0..n)
                .map(|t| {
                    let forward = headings[t].try_normalize().unwrap_or(first);
                    let left = Vec2::new(-forward.y, forward.x);
                    let root = planar[t] - forward * (self.radius + STANCE_GAP);
                    [1.0_f32, -1.0].map(|side| {
                        let p = root + forward * HANGING_PALM.x + left * (side * HANGING_PALM.y);
                        p.extend(HANGING_PALM.z)
                    })
                })
                .collect(),
        )
    }

    /// Distance of a world point to the nearest vertex of the posed mesh.
    fn distance(&self, pose: &Rigid, p: Vec3) -> f32 {
        self.gap(pose.object_point(p))
    }

    /// Distance of an object-frame point to the nearest vertex.
    fn gap(&self, q: Vec3) -> f32 {
        self.nearest_vertex(q).distance(q)
    }

    /// One palm's trajectory with every frame outside a contact (`labels`)
    /// pushed out to `clearance` from the vertices, along the ray from the
    /// object's centre; the push is eased over [`CLEARANCE_EASE`] frames
    /// next to contact frames and between frames that need none. It runs
    /// before the contacts' own eases, which then start from clear air.
    fn keep_clear(
        &self,
        clearance: f32,
        poses: &[Rigid],
        palms: &[Vec3],
        labels: &[bool],
    ) -> Vec<Vec3> {
        let centre = self.centre;
        let n = palms.len();
        let mut out = palms.to_vec();
        let free: Vec<bool> = labels.iter().map(|l| !l).collect();
        // Object-frame push per free frame (zero elsewhere).
        let push: Vec<Vec3> = (0..n)
            .map(|t| {
                if !free[t] {
                    return Vec3::ZERO;
                }
                let q = poses[t].object_point(out[t]);
                if self.gap(q) >= clearance {
                    return Vec3::ZERO;
                }
                let dir = (q - centre).try_normalize().unwrap_or(Vec3::Z);
                let far = q + dir * (CLEARANCE_STEP * CLEARANCE_MAX_STEPS as f32);
                self.first_clear(q, far, clearance).unwrap_or(far) - q
            })
            .collect();
        // Ease: each frame takes the largest push within reach, scaled down
        // with the distance to it, and none next to a contact.
        for t in 0..n {
            if !free[t] {
                continue;
            }
            let lo = t.saturating_sub(CLEARANCE_EASE);
            let hi = (t + CLEARANCE_EASE + 1).min(n);
            let near_contact = (lo..hi).filter(|&k| !free[k]).map(|k| k.abs_diff(t)).min();
            let mut best = Vec3::ZERO;
            for (k, p) in push.iter().enumerate().take(hi).skip(lo) {
                let w = 1.0 - k.abs_diff(t) as f32 / (CLEARANCE_EASE + 1) as f32;
                let scaled = *p * smoothstep(w);
                if scaled.length_squared() > best.length_squared() {
                    best = scaled;
                }
            }
            if let Some(d) = near_contact {
                best *= smoothstep(d as f32 / (CLEARANCE_EASE + 1) as f32);
            }
            if best != Vec3::ZERO {
                out[t] = poses[t].world_point(poses[t].object_point(out[t]) + best);
            }
        }
        out
    }

    /// A world point `p` moved towards `anchor` (world) until it is
    /// `clearance` from every vertex of the object posed at
    /// `(rotation, translation)`; `None` when it already is, or when even
    /// `anchor` is not. Used after the body is known, for a free palm whose
    /// arm cannot reach the point [`Self::solve`] cleared for it.
    pub fn retract(
        &self,
        pose: (Quat, Vec3),
        p: Vec3,
        anchor: Vec3,
        clearance: f32,
    ) -> Option<Vec3> {
        let rigid = Rigid {
            rotation: Mat3::from_quat(pose.0.normalize()),
            translation: pose.1,
        };
        let (from, to) = (rigid.object_point(p), rigid.object_point(anchor));
        let clear = |q: Vec3| self.gap(q) >= clearance;
        if clear(from) || !clear(to) {
            return None;
        }
        self.first_clear(from, to, clearance)
            .map(|q| rigid.world_point(q))
    }

    /// The first point `clearance` from every vertex on the way from `from`
    /// to `to` (object frame), walked in [`CLEARANCE_STEP`] steps, `from`
    /// itself excluded; `None` when none is.
    fn first_clear(&self, from: Vec3, to: Vec3, clearance: f32) -> Option<Vec3> {
        let steps = ((to - from).length() / CLEARANCE_STEP).ceil().max(1.0) as usize;
        (1..=steps)
            .map(|k| from.lerp(to, k as f32 / steps as f32))
            .find(|q| self.gap(*q) >= clearance)
    }

    /// Applies `mode` to predicted palm trajectories. `object_poses` are
    /// object-to-world `(rotation, translation)` per frame; all three
    /// sequences have the same length.
    pub fn solve(
        &self,
        mode: &ContactMode,
        object_poses: &[(Quat, Vec3)],
        left: &[Vec3],
        right: &[Vec3],
    ) -> Result<ContactResult, ContactError> {
        if left.len() != object_poses.len() || right.len() != object_poses.len() {
            return Err(ContactError::LengthMismatch {
                poses: object_poses.len(),
                left: left.len(),
                right: right.len(),
            });
        }
        if let ContactMode::Hysteresis(config) = mode {
            config.validate()?;
        }
        let poses = rigid_poses(object_poses)?;
        for (hand, palms) in [("left", left), ("right", right)] {
            if let Some(frame) = palms.iter().position(|p| !p.is_finite()) {
                return Err(ContactError::NonFinitePalm { hand, frame });
            }
        }
        let left_distance: Vec<f32> = poses
            .iter()
            .zip(left)
            .map(|(r, p)| self.distance(r, *p))
            .collect();
        let right_distance: Vec<f32> = poses
            .iter()
            .zip(right)
            .map(|(r, p)| self.distance(r, *p))
            .collect();
        let moving = match mode {
            ContactMode::Hysteresis(config) => object_moving(config, &poses, self.centre),
            _ => Vec::new(),
        };
        let stance = match mode {
            ContactMode::Hysteresis(config) if config.free_stance > 0.0 => {
                self.stance_palms(&poses)
            }
            _ => None,
        };
        // Per frame, whether this palm is the nearer one (ties: the left).
        let left_nearer: Vec<bool> = left_distance
            .iter()
            .zip(&right_distance)
            .map(|(l, r)| l <= r)
            .collect();
        let right_nearer: Vec<bool> = left_nearer.iter().map(|l| !l).collect();
        let solve_hand = |palms: &[Vec3], distances: &[f32], nearer: &[bool], side: f32| match mode
        {
            ContactMode::Reference => reference_hand(&poses, palms, distances),
            ContactMode::Hysteresis(config) => {
                // A palm within reach of a moving object holds it.
                let effective: Vec<f32> = distances
                    .iter()
                    .zip(&moving)
                    .zip(nearer)
                    .map(|((d, m), near)| {
                        if *m
                            && (*d < config.moving_reach || (config.moving_held_by_nearer && *near))
                        {
                            0.0
                        } else if !*m && !config.static_contacts {
                            // Nothing says a resting object is touched.
                            f32::INFINITY
                        } else {
                            *d
                        }
                    })
                    .collect();
                let snap = config.snap_to_surface.then_some(self);
                let spans = hysteresis_spans(config, &effective);
                let stanced;
                let palms = match &stance {
                    Some(stance) => {
                        stanced = toward_stance(config.free_stance, palms, stance, &spans, side);
                        &stanced[..]
                    }
                    _ => palms,
                };
                if config.clearance > 0.0 {
                    let mut labels = vec![false; palms.len()];
                    for &(start, end) in &spans {
                        labels[start..end].fill(true);
                    }
                    let clear = self.keep_clear(config.clearance, &poses, palms, &labels);
                    hysteresis_hand(config, &poses, &clear, &spans, snap, side)
                } else {
                    hysteresis_hand(config, &poses, palms, &spans, snap, side)
                }
            }
            ContactMode::Off => (
                palms.to_vec(),
                distances
                    .iter()
                    .map(|d| *d < REFERENCE_CONTACT_DISTANCE)
                    .collect(),
            ),
        };
        let (left_out, left_labels) = solve_hand(left, &left_distance, &left_nearer, 1.0);
        let (right_out, right_labels) = solve_hand(right, &right_distance, &right_nearer, -1.0);
        Ok(ContactResult {
            left: left_out,
            right: right_out,
            contacts: left_labels
                .iter()
                .zip(&right_labels)
                .map(|(l, r)| HandContact {
                    left: *l,
                    right: *r,
                })
                .collect(),
            left_distance,
            right_distance,
            object_moving: moving,
        })
    }
}

fn rigid_poses(poses: &[(Quat, Vec3)]) -> Result<Vec<Rigid>, ContactError> {
    poses
        .iter()
        .enumerate()
        .map(|(frame, (q, t))| {
            let len = q.length();
            if !q.is_finite() || !t.is_finite() || len < 1e-6 {
                return Err(ContactError::InvalidPose { frame });
            }
            Ok(Rigid {
                rotation: Mat3::from_quat(*q / len),
                translation: *t,
            })
        })
        .collect()
}

/// The released rule for one hand.
fn reference_hand(poses: &[Rigid], palms: &[Vec3], distances: &[f32]) -> (Vec<Vec3>, Vec<bool>) {
    let mut out = palms.to_vec();
    let mut labels = vec![false; palms.len()];
    if let Some(t0) = distances
        .iter()
        .position(|d| *d < REFERENCE_CONTACT_DISTANCE)
    {
        let attached = poses[t0].object_point(palms[t0]);
        for t in t0 + 1..palms.len() {
            out[t] = poses[t].world_point(attached);
        }
        labels[t0..].fill(true);
    }
    (out, labels)
}

/// Contact spans `[start, end)` of one hand after hysteresis and clean-up.
pub fn hysteresis_spans(config: &HysteresisConfig, distances: &[f32]) -> Vec<(usize, usize)> {
    let mut spans: Vec<(usize, usize)> = Vec::new();
    let mut start = None;
    for (t, d) in distances.iter().enumerate() {
        match start {
            None if *d < config.enter_distance => start = Some(t),
            Some(s) if *d > config.exit_distance => {
                spans.push((s, t));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        spans.push((s, distances.len()));
    }
    // Close short gaps, then drop short contacts.
    let mut merged: Vec<(usize, usize)> = Vec::with_capacity(spans.len());
    for span in spans {
        match merged.last_mut() {
            Some(last) if span.0 - last.1 < config.min_gap_frames => last.1 = span.1,
            _ => merged.push(span),
        }
    }
    merged.retain(|(s, e)| e - s >= config.min_contact_frames);
    merged
}

/// Per frame: does the object move (its vertex centroid, object frame
/// `centre`, or its rotation faster than the thresholds, by central
/// differences), dilated by the margin. The centroid, not the origin: a
/// mesh's origin may sit anywhere, and a tall object tilted about its foot
/// moves its bulk while its origin stays put.
fn object_moving(config: &HysteresisConfig, poses: &[Rigid], centre: Vec3) -> Vec<bool> {
    let n = poses.len();
    let raw: Vec<bool> = (0..n)
        .map(|t| {
            let (a, b) = (t.saturating_sub(1), (t + 1).min(n.saturating_sub(1)));
            if a == b {
                return false;
            }
            let dt = (b - a) as f32 / config.frame_rate;
            let speed = poses[b]
                .world_point(centre)
                .distance(poses[a].world_point(centre))
                / dt;
            // The angle of R_a⁻¹ R_b from its trace.
            let relative = poses[a].rotation.transpose() * poses[b].rotation;
            let trace = relative.x_axis.x + relative.y_axis.y + relative.z_axis.z;
            let angle = ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
            speed > config.moving_speed || angle / dt > config.moving_turn_rate
        })
        .collect();
    // Frame t is held when the object moves within `release` frames
    // before it or `lead` frames after it.
    let (lead, release) = (config.moving_margin_frames, config.release_margin_frames);
    (0..n)
        .map(|t| {
            raw[t.saturating_sub(release)..(t + lead + 1).min(n)]
                .iter()
                .any(|x| *x)
        })
        .collect()
}

/// Rigid attachment with easing for one hand over its contact `spans`
/// ([`hysteresis_spans`]); with `snap`, each held point is moved onto the
/// nearest mesh vertex.
fn hysteresis_hand(
    config: &HysteresisConfig,
    poses: &[Rigid],
    palms: &[Vec3],
    spans: &[(usize, usize)],
    snap: Option<&ContactSolver>,
    side: f32,
) -> (Vec<Vec3>, Vec<bool>) {
    let frames = palms.len();
    let mut out = palms.to_vec();
    let mut labels = vec![false; frames];
    // Frames needed to ease over a gap without the correction changing by
    // more than `max_blend_step` a frame (smoothstep's steepest slope is 1.5
    // per unit of its argument).
    let ease_length = |gap: f32| {
        let needed = (1.5 * gap / config.max_blend_step).ceil() as usize;
        config.blend_frames.max(needed).max(1)
    };
    for (i, &(start, end)) in spans.iter().enumerate() {
        // Where the palm holds the object: an object carried somewhere, where
        // a person walking behind it would hold it; otherwise the mean
        // object-frame position of the prediction over the span (the first
        // frame of a contact is usually still part of the reach).
        let hold = match snap {
            Some(solver) if config.travel_hold => solver.travel_hold(&poses[start..end], side),
            _ => None,
        }
        .unwrap_or_else(|| {
            let sum: Vec3 = (start..end).map(|t| poses[t].object_point(palms[t])).sum();
            sum / (end - start) as f32
        });
        let held = match snap {
            Some(solver) => solver.nearest_vertex(hold),
            None => hold,
        };
        let carried = |t: usize| poses[t].world_point(held);
        // The free trajectory is what `out` holds outside this span: the
        // prediction plus whatever an earlier span's ease-out still adds.
        let delta_in = carried(start) - out[start];
        let free_last = out[end - 1];

        // Ease in: add the onset correction gradually before the onset,
        // never reaching back into the previous span.
        let previous_end = if i == 0 { 0 } else { spans[i - 1].1 };
        let length = ease_length(delta_in.length()).min(start - previous_end);
        for k in 0..length {
            let w = smoothstep((k + 1) as f32 / (length + 1) as f32);
            out[start - length + k] += w * delta_in;
        }
        for (k, palm) in out[start..end].iter_mut().enumerate() {
            *palm = carried(start + k);
        }
        labels[start..end].fill(true);

        // Ease out: let the release correction decay after the release.
        let delta_out = carried(end - 1) - free_last;
        let length = ease_length(delta_out.length()).min(frames - end);
        for k in 0..length {
            let w = smoothstep((k + 1) as f32 / (length + 1) as f32);
            out[end + k] += (1.0 - w) * delta_out;
        }
    }
    (out, labels)
}

/// Each point's mean with its neighbours within `half` frames.
pub(crate) fn box_mean(values: &[glam::Vec2], half: usize) -> Vec<glam::Vec2> {
    (0..values.len())
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(values.len());
            values[lo..hi].iter().copied().sum::<glam::Vec2>() / (hi - lo) as f32
        })
        .collect()
}

/// The heading of a person who walks along with an object whose smoothed
/// horizontal centre track is `planar`: its latest travel over ±5 frames
/// (of at least 0.1 m), before the first travel the first one (0.1 m within
/// 10 frames), smoothed over ±10 frames (not normalised). Also that first
/// travel, `None` when there is none, in which case the heading is +x.
/// Shared by the free-palm stance and the no-learning animator.
pub(crate) fn travel_headings(planar: &[glam::Vec2]) -> (Option<glam::Vec2>, Vec<glam::Vec2>) {
    let n = planar.len();
    let first = (0..n.saturating_sub(1))
        .map(|t| planar[(t + 10).min(n - 1)] - planar[t])
        .find(|d| d.length() > 0.1)
        .and_then(|d| d.try_normalize());
    let mut current = first.unwrap_or(glam::Vec2::X);
    let headings: Vec<glam::Vec2> = (0..n)
        .map(|t| {
            let d = planar[(t + 5).min(n - 1)] - planar[t.saturating_sub(5)];
            if d.length() > 0.1
                && let Some(u) = d.try_normalize()
            {
                current = u;
            }
            current
        })
        .collect();
    (first, box_mean(&headings, 10))
}

/// `palms` moved by `weight` towards the stance palms of hand `side` (+1
/// left) outside the contact `spans`, fading to nothing over
/// [`FREE_STANCE_EASE`] frames before and after each span.
fn toward_stance(
    weight: f32,
    palms: &[Vec3],
    stance: &[[Vec3; 2]],
    spans: &[(usize, usize)],
    side: f32,
) -> Vec<Vec3> {
    let hand = usize::from(side < 0.0);
    (0..palms.len())
        .map(|t| {
            let to_span = spans
                .iter()
                .map(|&(start, end)| {
                    if t < start {
                        start - t
                    } else if t >= end {
                        t + 1 - end
                    } else {
                        0
                    }
                })
                .min()
                .unwrap_or(usize::MAX);
            let fade = smoothstep((to_span as f32 / (FREE_STANCE_EASE + 1) as f32).min(1.0));
            palms[t].lerp(stance[t][hand], weight * fade)
        })
        .collect()
}

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}
