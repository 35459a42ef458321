//! Interaction scripts: for each verb, the sequence of timeline steps
//! (approach, reach, lift, carry, put down, release, walk away) with
//! randomised distances, speeds, heights and durations.
//!
//! Conventions from [`super::objects`]: the person faces the object's +y
//! side, so in the person's root frame (x forward, y left) an object held
//! "as approached" has rotation `Rz(−π/2)`.

use std::f32::consts::{FRAC_PI_2, PI};

use glam::{Quat, Vec2, Vec3};

use super::animate::BodyDims;
use super::objects::{Grasp, ObjectModel};
use super::pcg::Pcg32;
use super::plan::{FrameGoal, Rigid, Timeline};

/// What the person does with the object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Verb {
    /// Walk up, lift with both hands, carry along a path, put down, step away.
    LiftCarry,
    /// Take a handle with the right hand and drag / roll the object behind.
    Drag,
    /// Push the object across the floor with both hands.
    Push,
    /// Pull the object across the floor while walking backwards.
    Pull,
    /// Tilt the object towards oneself, set it back, then turn it in place.
    TiltRotate,
    /// Lift the object overhead, lower it, carry it a few steps, put it down.
    LiftOverhead,
    /// Start while carrying, put the object down and walk away.
    PutDownWalkAway,
}

impl Verb {
    /// Every verb in a fixed order.
    pub const ALL: [Verb; 7] = [
        Verb::LiftCarry,
        Verb::Drag,
        Verb::Push,
        Verb::Pull,
        Verb::TiltRotate,
        Verb::LiftOverhead,
        Verb::PutDownWalkAway,
    ];

    /// Stable lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Verb::LiftCarry => "lift_carry",
            Verb::Drag => "drag",
            Verb::Push => "push",
            Verb::Pull => "pull",
            Verb::TiltRotate => "tilt_rotate",
            Verb::LiftOverhead => "lift_overhead",
            Verb::PutDownWalkAway => "put_down_walk_away",
        }
    }

    /// The verb with this [`Self::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|v| v.name() == name)
    }

    /// Whether `model` affords this verb.
    pub fn applies_to(self, model: &ObjectModel) -> bool {
        match self {
            Verb::LiftCarry | Verb::PutDownWalkAway => model.lift.is_some(),
            Verb::Drag => model.handle.is_some() && model.kind != super::objects::ObjectKind::Mop,
            // Pushing a face lower than a shin means crawling: not modelled.
            Verb::Push | Verb::Pull => model.push.is_some_and(|g| g[0].point.z >= 0.3),
            Verb::TiltRotate => model.tilt.is_some(),
            Verb::LiftOverhead => model.overhead && model.lift.is_some(),
        }
    }
}

fn facing(yaw: f32) -> Vec2 {
    Vec2::new(yaw.cos(), yaw.sin())
}

/// The approached orientation of the object in the root frame.
fn held_rotation() -> Quat {
    Quat::from_rotation_z(-FRAC_PI_2)
}

fn reachable(dims: &BodyDims, rel: &Rigid, grasps: &[Grasp; 2], slack: f32) -> bool {
    let shoulders = dims.shoulders_local();
    grasps
        .iter()
        .zip(shoulders)
        .all(|(g, s)| rel.apply(g.palm_target()).distance(s) <= slack * dims.arm)
}

/// The most comfortable pose, in the root frame, to hold an object by
/// `grasps` with the grasp midpoint at a height within `heights`.
fn hold_pose(
    model: &ObjectModel,
    grasps: &[Grasp; 2],
    dims: &BodyDims,
    heights: (f32, f32),
    prefer: f32,
) -> Option<Rigid> {
    let gz = (grasps[0].point.z + grasps[1].point.z) / 2.0;
    let mut best: Option<(f32, Rigid)> = None;
    for fi in 0..10 {
        let clearance = 0.12 + 0.03 * fi as f32;
        // Near face of the object at `clearance` in front of the pelvis.
        let forward = clearance + model.half_y;
        for hi in 0..=14 {
            let h = heights.0 + (heights.1 - heights.0) * hi as f32 / 14.0;
            let lift = h - gz;
            if lift < 0.05 {
                continue;
            }
            let rel = Rigid::new(held_rotation(), Vec3::new(forward, 0.0, lift));
            if !reachable(dims, &rel, grasps, 0.9) {
                continue;
            }
            let cost = (clearance - 0.2).powi(2) + (h - prefer).powi(2);
            if best.as_ref().is_none_or(|(c, _)| cost < *c) {
                best = Some((cost, rel));
            }
        }
    }
    best.map(|(_, r)| r)
}

/// Pose of the object on the floor, `clearance` in front of the person.
fn floor_rel(model: &ObjectModel, clearance: f32) -> Rigid {
    Rigid::new(
        held_rotation(),
        Vec3::new(model.half_y + clearance, 0.0, 0.0),
    )
}

/// A random starting point from which the person walks to `stand`.
fn approach_start(rng: &mut Pcg32, stand: Vec2, stand_yaw: f32) -> (Vec2, f32) {
    let dist = rng.range(1.2, 2.6);
    let off = rng.range(-0.7, 0.7);
    let start = stand - facing(stand_yaw + off) * dist;
    let to_stand = stand - start;
    let yaw = to_stand.y.atan2(to_stand.x) + rng.range(-0.4, 0.4);
    (start, yaw)
}

fn world_placement(rng: &mut Pcg32) -> (Vec2, f32) {
    (
        Vec2::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)),
        rng.range(-PI, PI),
    )
}

/// Timeline of a person starting `gap` in front of the object's −y side
/// after walking up from a random point.
fn approach(rng: &mut Pcg32, model: &ObjectModel, gap: f32, fps: f32) -> Timeline {
    let (pos, psi) = world_placement(rng);
    let object = Rigid::new(Quat::from_rotation_z(psi), pos.extend(0.0));
    let stand_yaw = psi + FRAC_PI_2;
    let stand = pos - facing(stand_yaw) * (model.half_y + gap);
    let (start, yaw) = approach_start(rng, stand, stand_yaw);
    let mut tl = Timeline::new(fps, start, yaw, object);
    tl.wait(rng.range(0.2, 0.6));
    tl.walk(stand, stand_yaw, rng.range(0.9, 1.3), false);
    tl.wait(rng.range(0.15, 0.4));
    tl
}

fn walk_on(
    tl: &mut Timeline,
    rng: &mut Pcg32,
    dist: (f32, f32),
    turn: f32,
    speed: (f32, f32),
    backwards: bool,
) {
    let (root, yaw) = tl.root();
    let bend = rng.range(-turn, turn);
    let d = rng.range(dist.0, dist.1);
    let dir = if backwards { -1.0 } else { 1.0 };
    let to = root + facing(yaw + bend * 0.5) * d * dir;
    tl.walk(to, yaw + bend, rng.range(speed.0, speed.1), backwards);
}

fn put_down_and_leave(tl: &mut Timeline, rng: &mut Pcg32, model: &ObjectModel) {
    tl.wait(rng.range(0.1, 0.3));
    tl.stop_carry();
    let to = tl.root_frame().mul(&floor_rel(model, rng.range(0.18, 0.3)));
    tl.move_object(to, rng.range(0.8, 1.2), 0.0);
    tl.release(rng.range(0.4, 0.7));
    leave(tl, rng);
}

fn leave(tl: &mut Timeline, rng: &mut Pcg32) {
    let (root, yaw) = tl.root();
    if rng.chance(0.5) {
        tl.walk(root - facing(yaw) * rng.range(0.3, 0.5), yaw, 0.5, true);
        tl.wait(rng.range(0.3, 0.8));
    } else {
        let back = yaw + PI + rng.range(-0.6, 0.6);
        tl.walk(root, back, 1.0, false);
        walk_on(tl, rng, (1.0, 2.0), 0.6, (0.9, 1.3), false);
    }
}

/// Builds the goals of `verb` on `model` for a body with `dims`; `None`
/// when the object cannot be handled this way by this body (out of reach).
pub fn script(
    verb: Verb,
    model: &ObjectModel,
    dims: &BodyDims,
    rng: &mut Pcg32,
    fps: f32,
) -> Option<Vec<FrameGoal>> {
    if !verb.applies_to(model) {
        return None;
    }
    let s = dims.scale;
    let carry_heights = (0.85 * s, 1.35 * s);
    match verb {
        Verb::LiftCarry | Verb::LiftOverhead => {
            let grasps = model.lift?;
            let carry = hold_pose(
                model,
                &grasps,
                dims,
                carry_heights,
                rng.range(0.95, 1.1) * s,
            )?;
            let overhead = if verb == Verb::LiftOverhead {
                let top = dims.shoulder_height;
                Some(hold_pose(
                    model,
                    &grasps,
                    dims,
                    (top + 0.2 * s, top + 0.5 * s),
                    top + 0.45 * s,
                )?)
            } else {
                None
            };
            let gap = rng.range(0.2, 0.32);
            let mut tl = approach(rng, model, gap, fps);
            tl.reach([Some(grasps[0]), Some(grasps[1])], rng.range(0.6, 0.9));
            tl.wait(rng.range(0.1, 0.3));
            tl.move_object_to_carry(carry, rng.range(0.8, 1.2));
            if let Some(up) = overhead {
                tl.wait(rng.range(0.1, 0.3));
                tl.move_object_to_carry(up, rng.range(0.9, 1.3));
                tl.wait(rng.range(0.4, 0.9));
                tl.move_object_to_carry(carry, rng.range(0.8, 1.1));
                walk_on(&mut tl, rng, (0.8, 2.0), 1.0, (0.6, 0.9), false);
            } else {
                tl.wait(rng.range(0.1, 0.3));
                walk_on(&mut tl, rng, (1.5, 3.5), 1.4, (0.7, 1.0), false);
            }
            put_down_and_leave(&mut tl, rng, model);
            Some(tl.finish())
        }
        Verb::PutDownWalkAway => {
            let grasps = model.lift?;
            let carry = hold_pose(
                model,
                &grasps,
                dims,
                carry_heights,
                rng.range(0.95, 1.1) * s,
            )?;
            let (pos, yaw) = world_placement(rng);
            let object = Rigid::new(Quat::from_rotation_z(yaw), pos.extend(0.0)).mul(&carry);
            let mut tl = Timeline::new(fps, pos, yaw, object);
            tl.hold([Some(grasps[0]), Some(grasps[1])]);
            tl.carry_at(carry);
            tl.wait(rng.range(0.1, 0.4));
            walk_on(&mut tl, rng, (1.5, 3.0), 1.2, (0.7, 1.0), false);
            put_down_and_leave(&mut tl, rng, model);
            Some(tl.finish())
        }
        Verb::Push | Verb::Pull => {
            let grasps = model.push?;
            // Stand where both hands reach the face with bent elbows.
            let gap = (0..12).map(|i| 0.25 + 0.03 * i as f32).rev().find(|&gap| {
                // Height is handled by bending; check the horizontal reach.
                let rel = floor_rel(model, gap);
                grasps.iter().zip(dims.shoulders_local()).all(|(g, sh)| {
                    (rel.apply(g.palm_target()) - sh).truncate().length() <= 0.75 * dims.arm
                })
            })?;
            let mut tl = approach(rng, model, gap, fps);
            tl.reach([Some(grasps[0]), Some(grasps[1])], rng.range(0.5, 0.8));
            tl.wait(rng.range(0.1, 0.3));
            tl.start_carry();
            if verb == Verb::Push {
                walk_on(&mut tl, rng, (1.0, 2.5), 0.8, (0.4, 0.7), false);
            } else {
                walk_on(&mut tl, rng, (0.8, 1.8), 0.5, (0.3, 0.5), true);
            }
            tl.wait(rng.range(0.1, 0.3));
            tl.stop_carry();
            tl.release(rng.range(0.4, 0.7));
            leave(&mut tl, rng);
            Some(tl.finish())
        }
        Verb::TiltRotate => {
            let grasps = model.tilt?;
            let tall = model.height > 1.1;
            let gap = if tall {
                rng.range(0.28, 0.36)
            } else {
                rng.range(0.2, 0.3)
            };
            let mut tl = approach(rng, model, gap, fps);
            tl.reach([Some(grasps[0]), Some(grasps[1])], rng.range(0.6, 0.9));
            tl.wait(rng.range(0.1, 0.3));
            let obj = tl.object();
            // Tip about the bottom edge nearest the person, so nothing dips
            // under the floor.
            let edge_y = model
                .mesh
                .vertices
                .iter()
                .filter(|v| v.z < 1e-3)
                .map(|v| v.y)
                .fold(0.0_f32, f32::min);
            let pivot_local = Vec3::new(0.0, edge_y, 0.0);
            let angle = if tall {
                rng.range(0.2, 0.35)
            } else {
                rng.range(0.2, 0.4)
            };
            let pivot = obj.apply(pivot_local);
            let axis = obj.rotation * Vec3::X;
            tl.pivot_object(
                pivot,
                Quat::from_axis_angle(axis, angle),
                rng.range(0.7, 1.0),
                0.0,
            );
            tl.wait(rng.range(0.2, 0.5));
            tl.pivot_object(
                pivot,
                Quat::from_axis_angle(axis, -angle),
                rng.range(0.7, 1.0),
                0.0,
            );
            let spin = rng.sign() * rng.range(0.4, 0.9);
            let centre = tl.object().apply(Vec3::ZERO);
            tl.pivot_object(
                centre,
                Quat::from_rotation_z(spin),
                rng.range(1.0, 1.5),
                0.3 * spin,
            );
            tl.wait(rng.range(0.1, 0.3));
            tl.release(rng.range(0.4, 0.7));
            leave(&mut tl, rng);
            Some(tl.finish())
        }
        Verb::Drag => {
            let handle = model.handle?;
            let tilt = model.drag_tilt;
            let edge = Vec3::new(0.0, -model.half_y, 0.0);
            // Forward travel of the handle when the object tips about its
            // −y bottom edge (object −y is the person's forward).
            let tipped = edge + Quat::from_rotation_x(tilt) * (handle.point - edge);
            let travel = handle.point.y - tipped.y;
            let hand_local = Vec2::new(
                -0.05 * s - travel / 2.0,
                -(dims.shoulder_half_width + 0.12 * s),
            );
            // Object yawed so its −y side faces forward: Rz(+π/2).
            let rot = Quat::from_rotation_z(FRAC_PI_2);
            let handle_xy = (rot * handle.point).truncate();
            let upright = Rigid::new(rot, (hand_local - handle_xy).extend(0.0));
            let dragged = Rigid::new(rot * Quat::from_rotation_x(tilt), Vec3::ZERO);
            let dragged = Rigid::new(
                dragged.rotation,
                upright.apply(edge) - dragged.rotation * edge,
            );
            if !reachable_one(dims, &upright, &handle, 1)
                || !reachable_one(dims, &dragged, &handle, 1)
            {
                return None;
            }
            let (pos, yaw) = world_placement(rng);
            let stand_frame = Rigid::new(Quat::from_rotation_z(yaw), pos.extend(0.0));
            let object = stand_frame.mul(&upright);
            let (start, start_yaw) = approach_start(rng, pos, yaw);
            let mut tl = Timeline::new(fps, start, start_yaw, object);
            tl.wait(rng.range(0.2, 0.5));
            tl.walk(pos, yaw, rng.range(0.9, 1.2), false);
            tl.wait(rng.range(0.1, 0.3));
            tl.reach([None, Some(handle)], rng.range(0.5, 0.8));
            if tilt > 0.0 {
                let o = tl.object();
                tl.pivot_object(
                    o.apply(edge),
                    Quat::from_axis_angle(o.rotation * Vec3::X, tilt),
                    rng.range(0.6, 0.9),
                    0.0,
                );
            }
            tl.start_carry();
            walk_on(&mut tl, rng, (2.0, 4.0), 1.2, (0.8, 1.2), false);
            tl.wait(rng.range(0.1, 0.3));
            tl.stop_carry();
            if tilt > 0.0 {
                let o = tl.object();
                tl.pivot_object(
                    o.apply(edge),
                    Quat::from_axis_angle(o.rotation * Vec3::X, -tilt),
                    rng.range(0.6, 0.9),
                    0.0,
                );
            }
            tl.release(rng.range(0.4, 0.6));
            leave(&mut tl, rng);
            Some(tl.finish())
        }
    }
}

fn reachable_one(dims: &BodyDims, rel: &Rigid, grasp: &Grasp, hand: usize) -> bool {
    rel.apply(grasp.palm_target())
        .distance(dims.shoulders_local()[hand])
        <= 0.95 * dims.arm
}
