//! Canonical frames: the reference rule from the human root, the object rule
//! for inference, and their inverses.

use glam::{Quat, Vec2, Vec3};
use omomo::canon::CanonFrame;
use proptest::prelude::*;

fn quat_strategy() -> impl Strategy<Value = Quat> {
    (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0)
        .prop_filter("non-zero", |(x, y, z, w)| {
            x * x + y * y + z * z + w * w > 0.01
        })
        .prop_map(|(x, y, z, w)| Quat::from_xyzw(x, y, z, w).normalize())
}

fn vec_strategy(scale: f32) -> impl Strategy<Value = Vec3> {
    (-scale..scale, -scale..scale, -scale..scale).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// `quat_between([1,0,0], forward)` of `lafan1/utils.py`, written out as the
/// reference does it (w = |x||y| + x·y, xyz = x × y, then normalised).
fn reference_yaw_quat(root: Quat) -> Quat {
    let f = root * Vec3::X;
    let forward = Vec3::new(f.x, f.y, 0.0).normalize();
    let x = Vec3::X;
    let c = x.cross(forward);
    Quat::from_xyzw(
        c.x,
        c.y,
        c.z,
        x.length() * forward.length() + x.dot(forward),
    )
    .normalize()
}

proptest! {
    #[test]
    fn root_frame_puts_the_first_root_at_the_origin_facing_minus_y(
        root_rot in quat_strategy(), root_pos in vec_strategy(5.0),
    ) {
        let left = root_rot * Vec3::X;
        prop_assume!(Vec2::new(left.x, left.y).length() > 0.05);
        let frame = CanonFrame::from_root(root_pos, root_rot);
        let to_c = frame.to_canonical();
        let p = to_c.point(root_pos);
        prop_assert!(p.x.abs() < 1e-4 && p.y.abs() < 1e-4, "{p}");
        prop_assert!((p.z - root_pos.z).abs() < 1e-5, "height changed: {p}");
        let left_c = to_c.rotation(root_rot) * Vec3::X;
        prop_assert!(left_c.y.abs() < 1e-4, "{left_c}");
        prop_assert!(left_c.x > 0.0, "{left_c}");
        // Same rotation as the reference's quat_inv(yrot).
        let reference = reference_yaw_quat(root_rot).inverse();
        prop_assert!(to_c.rotation.dot(reference).abs() > 1.0 - 1e-5);
    }

    #[test]
    fn to_world_inverts_to_canonical(
        root_rot in quat_strategy(), root_pos in vec_strategy(5.0),
        p in vec_strategy(3.0), q in quat_strategy(),
    ) {
        let frame = CanonFrame::from_root(root_pos, root_rot);
        let (c, w) = (frame.to_canonical(), frame.to_world());
        prop_assert!((w.point(c.point(p)) - p).length() < 1e-4);
        prop_assert!(w.rotation(c.rotation(q)).dot(q).abs() > 1.0 - 1e-5);
        let (q2, t2) = w.pose(c.pose((q, p)));
        prop_assert!(q2.dot(q).abs() > 1.0 - 1e-5 && (t2 - p).length() < 1e-4);
    }

    #[test]
    fn object_and_human_move_rigidly_together(
        root_rot in quat_strategy(), root_pos in vec_strategy(5.0),
        obj_rot in quat_strategy(), obj_pos in vec_strategy(5.0),
        hand in vec_strategy(5.0), vertex in vec_strategy(0.5),
    ) {
        let to_c = CanonFrame::from_root(root_pos, root_rot).to_canonical();
        let world_vertex = obj_rot * vertex + obj_pos;
        let (cq, ct) = to_c.pose((obj_rot, obj_pos));
        let canonical_vertex = cq * vertex + ct;
        // Canonicalising the moved vertex = moving it with the canonical pose.
        prop_assert!((canonical_vertex - to_c.point(world_vertex)).length() < 1e-4);
        // Hand-object distances are unchanged.
        let d_world = hand.distance(world_vertex);
        let d_canon = to_c.point(hand).distance(canonical_vertex);
        prop_assert!((d_world - d_canon).abs() < 1e-4);
    }

    #[test]
    fn object_frame_centres_the_object_and_aligns_its_x_axis(
        obj_rot in quat_strategy(), obj_pos in vec_strategy(5.0),
        centroid in vec_strategy(0.3), target in (-1.0f32..1.0, -1.0f32..1.0),
    ) {
        let frame = CanonFrame::from_object_placed((obj_rot, obj_pos), centroid, Vec2::new(target.0, target.1));
        let to_c = frame.to_canonical();
        let c = to_c.point(obj_rot * centroid + obj_pos);
        prop_assert!((c.x - target.0).abs() < 1e-4 && (c.y - target.1).abs() < 1e-4, "{c}");
        prop_assert!((c.z - (obj_rot * centroid + obj_pos).z).abs() < 1e-5);
        let x_world = obj_rot * Vec3::X;
        if Vec2::new(x_world.x, x_world.y).length() > 0.05 {
            let x_c = to_c.rotation(obj_rot) * Vec3::X;
            prop_assert!(x_c.y.abs() < 1e-4 && x_c.x > 0.0, "{x_c}");
        }
    }
}

#[test]
fn yaw_heading_of_a_turned_person() {
    // A person turned 90° to their left: the root x-axis (their left) is
    // world +y, so the canonical rotation is -90° about z.
    let root = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
    let frame = CanonFrame::from_root(Vec3::new(2.0, 3.0, 0.9), root);
    assert!((frame.yaw - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    let p = frame.to_canonical().point(Vec3::new(2.0, 4.0, 0.9));
    // One metre along the person's left lands one metre along +x.
    assert!((p - Vec3::new(1.0, 0.0, 0.9)).length() < 1e-5, "{p}");
}

#[test]
fn vertical_axes_fall_back_to_the_other_horizontal_axis() {
    // Root x-axis straight up (lying on the right side): heading from z.
    let lying = Quat::from_rotation_y(-std::f32::consts::FRAC_PI_2);
    assert!((lying * Vec3::X - Vec3::Z).length() < 1e-6);
    let frame = CanonFrame::from_root(Vec3::ZERO, lying);
    assert!(frame.yaw.is_finite());
    let fwd = frame.to_canonical().rotation(lying) * Vec3::Z;
    assert!((fwd - Vec3::new(0.0, -1.0, 0.0)).length() < 1e-5, "{fwd}");
    // Object with its x-axis vertical: its y-axis becomes +y.
    let tipped = Quat::from_rotation_z(0.7) * Quat::from_rotation_y(-std::f32::consts::FRAC_PI_2);
    let frame = CanonFrame::from_object((tipped, Vec3::new(1.0, 1.0, 0.0)), Vec3::ZERO);
    let y_c = frame.to_canonical().rotation(tipped) * Vec3::Y;
    assert!((y_c - Vec3::Y).length() < 1e-5, "{y_c}");
}

#[test]
fn identity_frame_changes_nothing() {
    let t = CanonFrame::IDENTITY.to_canonical();
    let p = Vec3::new(1.0, -2.0, 3.0);
    assert_eq!(t.point(p), p);
    let mut joints = vec![[p; 24]; 2];
    t.joint_frames_in_place(&mut joints);
    assert_eq!(joints[1][23], p);
}

#[test]
fn batch_helpers_equal_the_single_item_functions() {
    let frame = CanonFrame::from_root(Vec3::new(1.0, 2.0, 0.9), Quat::from_rotation_z(1.2));
    let to_c = frame.to_canonical();
    let mut joints = vec![[Vec3::new(0.3, -0.2, 1.1); 24]; 3];
    joints[2][5] = Vec3::new(-4.0, 1.0, 0.1);
    let expected = to_c.point(joints[2][5]);
    to_c.joint_frames_in_place(&mut joints);
    assert_eq!(joints[2][5], expected);
    let q = Quat::from_rotation_x(0.4);
    let mut rots = vec![[q; 22]; 2];
    to_c.rotation_frames_in_place(&mut rots);
    assert_eq!(rots[1][21], to_c.rotation(q));
    let mut poses = vec![(q, Vec3::ONE); 2];
    to_c.poses_in_place(&mut poses);
    assert_eq!(poses[0], to_c.pose((q, Vec3::ONE)));
}
