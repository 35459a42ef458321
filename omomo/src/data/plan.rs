//! The interaction timeline: per-frame goals (root path, object pose, hand
//! goals) built from a few high-level steps — walk, wait, reach, release,
//! move the object, carry.
//!
//! The root frame of the person is `(position on the floor, facing yaw)`:
//! local x is forward, local y is left. A carried object keeps a fixed pose
//! in that frame, so the object follows wherever the person walks; grasps are
//! points in the object frame, so hands follow the object.

use glam::{Quat, Vec2, Vec3};

use super::objects::Grasp;

/// A rigid pose `(rotation, translation)`: object-to-world or object-to-root.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    /// Rotation.
    pub rotation: Quat,
    /// Translation, metres.
    pub translation: Vec3,
}

impl Rigid {
    /// A pose from its parts.
    pub fn new(rotation: Quat, translation: Vec3) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// `self ∘ other`.
    pub fn mul(&self, other: &Rigid) -> Rigid {
        Rigid::new(
            (self.rotation * other.rotation).normalize(),
            self.rotation * other.translation + self.translation,
        )
    }

    /// The inverse pose.
    pub fn inverse(&self) -> Rigid {
        let inv = self.rotation.inverse();
        Rigid::new(inv, -(inv * self.translation))
    }

    /// Maps a point.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        self.rotation * p + self.translation
    }

    /// Interpolates (lerp + slerp).
    pub fn lerp(&self, other: &Rigid, w: f32) -> Rigid {
        Rigid::new(
            self.rotation.slerp(other.rotation, w).normalize(),
            self.translation.lerp(other.translation, w),
        )
    }
}

/// What one hand should do in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandGoal {
    /// IK weight: 0 = follow the mocap arm, 1 = palm on the grasp.
    pub weight: f32,
    /// The grasp (object frame), when the hand is reaching, holding or
    /// releasing.
    pub grasp: Option<Grasp>,
    /// The palm is on the object this frame (ground-truth contact).
    pub attached: bool,
}

impl HandGoal {
    const FREE: HandGoal = HandGoal {
        weight: 0.0,
        grasp: None,
        attached: false,
    };
}

/// Everything the animator needs for one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameGoal {
    /// Root position on the floor, metres.
    pub root: Vec2,
    /// Facing yaw, radians (angle of the forward direction).
    pub yaw: f32,
    /// Object-to-world pose.
    pub object: Rigid,
    /// Left and right hand.
    pub hands: [HandGoal; 2],
}

/// Builds the per-frame goals of one interaction.
#[derive(Debug, Clone)]
pub struct Timeline {
    fps: f32,
    root: Vec2,
    yaw: f32,
    object: Rigid,
    hands: [HandGoal; 2],
    carried: Option<Rigid>,
    frames: Vec<FrameGoal>,
}

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

impl Timeline {
    /// A timeline starting at `root`/`yaw` with the object at `object`.
    pub fn new(fps: f32, root: Vec2, yaw: f32, object: Rigid) -> Self {
        Self {
            fps,
            root,
            yaw,
            object,
            hands: [HandGoal::FREE; 2],
            carried: None,
            frames: Vec::new(),
        }
    }

    /// The person's root frame (floor level) as a pose.
    pub fn root_frame(&self) -> Rigid {
        Rigid::new(Quat::from_rotation_z(self.yaw), self.root.extend(0.0))
    }

    /// The current object pose.
    pub fn object(&self) -> Rigid {
        self.object
    }

    /// The current root position and yaw.
    pub fn root(&self) -> (Vec2, f32) {
        (self.root, self.yaw)
    }

    /// Frames so far.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether no frame was emitted yet.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    fn frames_for(&self, seconds: f32) -> usize {
        ((seconds * self.fps).round() as usize).max(1)
    }

    fn emit(&mut self) {
        if let Some(rel) = self.carried {
            self.object = self.root_frame().mul(&rel);
        }
        self.frames.push(FrameGoal {
            root: self.root,
            yaw: self.yaw,
            object: self.object,
            hands: self.hands,
        });
    }

    /// Stands still for `seconds`.
    pub fn wait(&mut self, seconds: f32) {
        for _ in 0..self.frames_for(seconds) {
            self.emit();
        }
    }

    /// Starts carrying: from now on the object keeps its current pose in the
    /// root frame.
    pub fn start_carry(&mut self) {
        self.carried = Some(self.root_frame().inverse().mul(&self.object));
    }

    /// Stops carrying (the object stays where it is).
    pub fn stop_carry(&mut self) {
        self.carried = None;
    }

    /// Holds the object at `rel` in the root frame from now on.
    pub fn carry_at(&mut self, rel: Rigid) {
        self.carried = Some(rel);
    }

    /// Sets the hands as already holding `grasps` (a sequence that starts
    /// mid-carry).
    pub fn hold(&mut self, grasps: [Option<Grasp>; 2]) {
        for (h, g) in self.hands.iter_mut().zip(grasps) {
            *h = HandGoal {
                weight: if g.is_some() { 1.0 } else { 0.0 },
                grasp: g,
                attached: g.is_some(),
            };
        }
    }

    /// Reaches for `grasps` over `seconds` (IK weight 0 → 1); contact starts
    /// on the last frame.
    pub fn reach(&mut self, grasps: [Option<Grasp>; 2], seconds: f32) {
        let n = self.frames_for(seconds);
        for i in 0..n {
            let w = smoothstep((i + 1) as f32 / n as f32);
            for (h, g) in self.hands.iter_mut().zip(grasps) {
                if g.is_some() {
                    *h = HandGoal {
                        weight: w,
                        grasp: g,
                        attached: i + 1 == n,
                    };
                }
            }
            self.emit();
        }
    }

    /// Lets go of the object over `seconds` (IK weight 1 → 0).
    pub fn release(&mut self, seconds: f32) {
        let n = self.frames_for(seconds);
        let start = self.hands;
        for i in 0..n {
            let w = 1.0 - smoothstep((i + 1) as f32 / n as f32);
            for (h, s) in self.hands.iter_mut().zip(start) {
                if s.grasp.is_some() {
                    *h = HandGoal {
                        weight: s.weight.min(1.0) * w,
                        grasp: s.grasp,
                        attached: false,
                    };
                }
            }
            self.emit();
        }
        self.hands = [HandGoal::FREE; 2];
    }

    /// Moves the object to `to` (world) over `seconds` while the person
    /// stands, turning the root by `turn` radians on the way.
    pub fn move_object(&mut self, to: Rigid, seconds: f32, turn: f32) {
        let was_carried = self.carried.take();
        let n = self.frames_for(seconds);
        let (from, yaw0) = (self.object, self.yaw);
        for i in 0..n {
            let w = smoothstep((i + 1) as f32 / n as f32);
            self.object = from.lerp(&to, w);
            self.yaw = yaw0 + turn * w;
            self.emit();
        }
        self.carried = was_carried.map(|_| self.root_frame().inverse().mul(&self.object));
    }

    /// Moves the object to `rel` in the root frame (e.g. from the floor to the
    /// carry pose) while standing; the object is carried afterwards.
    pub fn move_object_to_carry(&mut self, rel: Rigid, seconds: f32) {
        let to = self.root_frame().mul(&rel);
        self.carried = None;
        self.move_object(to, seconds, 0.0);
        self.carried = Some(rel);
    }

    /// Rotates the object about a world pivot by `rotation` over `seconds`.
    pub fn pivot_object(&mut self, pivot: Vec3, rotation: Quat, seconds: f32, turn: f32) {
        let n = self.frames_for(seconds);
        let (from, yaw0) = (self.object, self.yaw);
        let carried = self.carried.take();
        for i in 0..n {
            let w = smoothstep((i + 1) as f32 / n as f32);
            let q = Quat::IDENTITY.slerp(rotation, w);
            self.object = Rigid::new(
                (q * from.rotation).normalize(),
                pivot + q * (from.translation - pivot),
            );
            self.yaw = yaw0 + turn * w;
            self.emit();
        }
        self.carried = carried.map(|_| self.root_frame().inverse().mul(&self.object));
    }

    /// Walks along a smooth curve to `to`, arriving with facing `to_yaw`, at
    /// a cruise speed of `speed` m/s (accelerating and braking over ≈0.5 s).
    /// With `backwards` the person walks facing away from the direction of
    /// travel. Turns on the spot when `to` is (nearly) the current position.
    pub fn walk(&mut self, to: Vec2, to_yaw: f32, speed: f32, backwards: bool) {
        let from = self.root;
        let dist = from.distance(to);
        let yaw0 = self.yaw;
        let dyaw = super::kin::wrap_angle(to_yaw - yaw0);
        if dist < 0.05 {
            let n = self.frames_for(dyaw.abs() / 1.5 + 0.2);
            for i in 0..n {
                let w = smoothstep((i + 1) as f32 / n as f32);
                self.root = from.lerp(to, w);
                self.yaw = yaw0 + dyaw * w;
                self.emit();
            }
            return;
        }
        let dir = |yaw: f32| Vec2::new(yaw.cos(), yaw.sin()) * if backwards { -1.0 } else { 1.0 };
        let (t0, t1) = (dir(yaw0) * dist, dir(yaw0 + dyaw) * dist);
        let hermite = |s: f32| {
            let (s2, s3) = (s * s, s * s * s);
            from * (2.0 * s3 - 3.0 * s2 + 1.0)
                + t0 * (s3 - 2.0 * s2 + s)
                + to * (-2.0 * s3 + 3.0 * s2)
                + t1 * (s3 - s2)
        };
        // Arc-length table.
        let samples = 200;
        let mut cum = vec![0.0_f32; samples + 1];
        let mut prev = from;
        for k in 1..=samples {
            let p = hermite(k as f32 / samples as f32);
            cum[k] = cum[k - 1] + prev.distance(p);
            prev = p;
        }
        let length = cum[samples];
        let ramp = 0.5_f32;
        let cruise = ((length - speed * ramp) / speed).max(0.0);
        let total = cruise + 2.0 * ramp;
        let v = length / (cruise + ramp);
        let n = self.frames_for(total);
        let mut unwrapped = yaw0;
        for i in 0..n {
            let t = (i + 1) as f32 / n as f32 * total;
            // Trapezoid speed profile with peak v.
            let s_len = if t < ramp {
                0.5 * v * t * t / ramp
            } else if t < ramp + cruise {
                0.5 * v * ramp + v * (t - ramp)
            } else {
                let r = (total - t).max(0.0);
                length - 0.5 * v * r * r / ramp
            };
            let k = cum.partition_point(|&c| c < s_len).clamp(1, samples);
            let w = ((s_len - cum[k - 1]) / (cum[k] - cum[k - 1]).max(1e-9)).clamp(0.0, 1.0);
            let s = (k as f32 - 1.0 + w) / samples as f32;
            let p = hermite(s);
            let ahead = hermite((s + 0.01).min(1.0)) - hermite((s - 0.01).max(0.0));
            let travel = if backwards { -ahead } else { ahead };
            if travel.length() > 1e-6 {
                let y = travel.y.atan2(travel.x);
                unwrapped += super::kin::wrap_angle(y - unwrapped);
            }
            self.root = p;
            self.yaw = unwrapped;
            self.emit();
        }
        self.root = to;
    }

    /// The finished goals.
    pub fn finish(self) -> Vec<FrameGoal> {
        self.frames
    }
}
