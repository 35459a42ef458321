//! Calibration recovers a known rig offset from noisy frames and reports
//! the spread; pose composition identities hold for any poses (proptest).

use capture_format::RigidPose;
use capture_format::offset::{OffsetError, OffsetSource, calibrate_offset};
use capture_format::resample::{interpolate, resample};
use glam::{DQuat, DVec3};
use proptest::prelude::*;

/// A small deterministic generator (splitmix64) so the test needs no RNG crate.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-300), self.next());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
    fn vec(&mut self, scale: f64) -> DVec3 {
        DVec3::new(self.normal(), self.normal(), self.normal()) * scale
    }
    fn rotation(&mut self) -> DQuat {
        DQuat::from_xyzw(self.normal(), self.normal(), self.normal(), self.normal()).normalize()
    }
}

fn known_offset() -> RigidPose {
    RigidPose::new(
        DQuat::from_euler(glam::EulerRot::ZYX, 1.0, 0.2, -0.4),
        DVec3::new(0.05, 0.2, -0.1),
    )
}

/// Object poses, and camera poses `T_W_O · T_O_C · noise`.
fn frames(
    rng: &mut Rng,
    n: usize,
    noise_rad: f64,
    noise_m: f64,
) -> (Vec<RigidPose>, Vec<RigidPose>) {
    let offset = known_offset();
    let mut cams = Vec::new();
    let mut objs = Vec::new();
    for _ in 0..n {
        let object = RigidPose::new(rng.rotation(), rng.vec(1.0));
        let noise = RigidPose::new(
            DQuat::from_scaled_axis(rng.vec(noise_rad)),
            rng.vec(noise_m),
        );
        cams.push(object.mul(&offset).mul(&noise));
        objs.push(object);
    }
    (cams, objs)
}

#[test]
fn exact_frames_recover_the_offset_with_zero_spread() {
    let (cams, objs) = frames(&mut Rng(1), 10, 0.0, 0.0);
    let cal = calibrate_offset(&cams, &objs).unwrap();
    let offset = known_offset();
    assert_eq!(cal.offset.source, OffsetSource::Calibrated);
    assert!(cal.offset.obj_from_cam.rotation.dot(offset.rotation).abs() > 1.0 - 1e-14);
    assert!((cal.offset.obj_from_cam.translation - offset.translation).length() < 1e-12);
    assert!(
        cal.rotation_spread_deg.max < 1e-5,
        "{:?}",
        cal.rotation_spread_deg
    );
    assert!(cal.translation_spread_m.max < 1e-12);
}

#[test]
fn noisy_frames_recover_the_offset_and_report_the_noise() {
    // 1° and 5 mm per-axis noise, 200 frames.
    let noise_rad = 1f64.to_radians();
    let (cams, objs) = frames(&mut Rng(7), 200, noise_rad, 0.005);
    let cal = calibrate_offset(&cams, &objs).unwrap();
    let offset = known_offset();
    let angle_err = cal
        .offset
        .obj_from_cam
        .rotation
        .angle_between(offset.rotation)
        .to_degrees();
    assert!(angle_err < 0.3, "mean rotation off by {angle_err}°");
    // The noise is applied in the camera frame, so its translation part is
    // rotated by the offset's lever arm as well; 2 mm bounds the mean.
    let t_err = (cal.offset.obj_from_cam.translation - offset.translation).length();
    assert!(t_err < 0.002, "mean translation off by {t_err} m");
    // RMS angle of a 3-D isotropic 1° noise is √3 ≈ 1.73°.
    let rms = cal.rotation_spread_deg.rms;
    assert!((1.4..2.1).contains(&rms), "rotation rms {rms}");
    assert!(cal.rotation_spread_deg.max > rms);
    // Translation spread: ≈ √3 · 5 mm, plus the rotation noise times |t| (≈ 0.23 m).
    let t_rms = cal.translation_spread_m.rms;
    assert!((0.007..0.014).contains(&t_rms), "translation rms {t_rms}");
}

#[test]
fn calibration_input_errors() {
    let (cams, objs) = frames(&mut Rng(3), 4, 0.0, 0.0);
    assert!(matches!(
        calibrate_offset(&cams, &objs[..3]),
        Err(OffsetError::LengthMismatch {
            cameras: 4,
            objects: 3
        })
    ));
    assert!(matches!(
        calibrate_offset(&[], &[]),
        Err(OffsetError::NoFrames)
    ));
    let mut bad = cams.clone();
    bad[2].translation.x = f64::NAN;
    assert!(matches!(
        calibrate_offset(&bad, &objs),
        Err(OffsetError::NonFinitePose { frame: 2 })
    ));
    // Uniformly random "offsets" (the mount is not rigid at all) have no mean.
    let mut rng = Rng(11);
    let random: Vec<RigidPose> = (0..400)
        .map(|_| RigidPose::new(rng.rotation(), DVec3::ZERO))
        .collect();
    let identity = vec![RigidPose::IDENTITY; 400];
    assert!(matches!(
        calibrate_offset(&random, &identity),
        Err(OffsetError::DegenerateMean { .. })
    ));
}

fn quat() -> impl Strategy<Value = DQuat> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_filter("non-zero", |(x, y, z, w)| {
            x * x + y * y + z * z + w * w > 1e-3
        })
        .prop_map(|(x, y, z, w)| DQuat::from_xyzw(x, y, z, w).normalize())
}

fn pose() -> impl Strategy<Value = RigidPose> {
    (quat(), -5.0..5.0f64, -5.0..5.0f64, -5.0..5.0f64)
        .prop_map(|(q, x, y, z)| RigidPose::new(q, DVec3::new(x, y, z)))
}

fn close(a: &RigidPose, b: &RigidPose, tol: f64) -> bool {
    a.rotation.dot(b.rotation).abs() > 1.0 - tol && (a.translation - b.translation).length() < tol
}

proptest! {
    /// T_W_O = T_W_C · inv(T_O_C) inverts T_W_C = T_W_O · T_O_C, and the
    /// object's motion relative to frame 0 does not depend on the world.
    #[test]
    fn object_pose_composition_identities(cam0 in pose(), cam1 in pose(), offset in pose(), world in pose()) {
        let obj0 = cam0.mul(&offset.inverse());
        prop_assert!(close(&obj0.mul(&offset), &cam0, 1e-9));
        let obj1 = cam1.mul(&offset.inverse());
        let rel = obj0.inverse().mul(&obj1);
        let moved_rel = world.mul(&cam0).mul(&offset.inverse()).inverse()
            .mul(&world.mul(&cam1).mul(&offset.inverse()));
        prop_assert!(close(&rel, &moved_rel, 1e-9));
        // Calibrating from these two frames gives the offset back.
        let cal = calibrate_offset(&[cam0, cam1], &[obj0, obj1]).unwrap();
        prop_assert!(close(&cal.offset.obj_from_cam, &offset, 1e-9));
    }

    /// y-up → z-up maps (x, y, z) to (x, -z, y) and keeps +y → +z.
    #[test]
    fn yup_to_zup_permutes_axes(x in -10.0..10.0f64, y in -10.0..10.0f64, z in -10.0..10.0f64) {
        let p = capture_format::geometry::yup_to_zup() * DVec3::new(x, y, z);
        prop_assert!((p - DVec3::new(x, -z, y)).length() < 1e-12);
    }

    /// Resampling constant linear and angular velocity motion from irregular
    /// samples reproduces the motion at every output time.
    #[test]
    fn resampling_constant_velocity_is_exact(
        start in quat(),
        axis in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_filter("axis", |(x, y, z)| x * x + y * y + z * z > 1e-2),
        omega in -6.0..6.0f64,
        velocity in (-2.0..2.0f64, -2.0..2.0f64, -2.0..2.0f64),
        p0 in (-2.0..2.0f64, -2.0..2.0f64, -2.0..2.0f64),
        dts in prop::collection::vec(0.005..0.05f64, 2..60),
        fps in prop::sample::select(vec![24.0, 30.0, 60.0]),
    ) {
        let axis = DVec3::new(axis.0, axis.1, axis.2).normalize();
        let v = DVec3::new(velocity.0, velocity.1, velocity.2);
        let p0 = DVec3::new(p0.0, p0.1, p0.2);
        let at = |t: f64| RigidPose::new(DQuat::from_axis_angle(axis, omega * t) * start, p0 + v * t);
        let mut times = vec![0.0];
        for dt in &dts {
            times.push(times.last().unwrap() + dt);
        }
        // Store every other sample in the opposite hemisphere.
        let poses: Vec<RigidPose> = times.iter().enumerate().map(|(i, &t)| {
            let p = at(t);
            if i % 2 == 1 { RigidPose::new(-p.rotation, p.translation) } else { p }
        }).collect();
        let out = resample(&times, &poses, fps);
        let expected_len = ((times.last().unwrap() * fps) + 1e-9).floor() as usize + 1;
        prop_assert_eq!(out.len(), expected_len);
        for (k, pose) in out.iter().enumerate() {
            let truth = at(k as f64 / fps);
            prop_assert!(pose.rotation.dot(truth.rotation).abs() > 1.0 - 1e-12, "frame {} rotation", k);
            prop_assert!((pose.translation - truth.translation).length() < 1e-6, "frame {} translation", k);
            if k > 0 {
                prop_assert!(pose.rotation.dot(out[k - 1].rotation) >= 0.0, "hemisphere flip at {}", k);
            }
        }
    }

    /// Slerp between a quaternion and the negation of its neighbour takes the
    /// short arc: the midpoint is as far from both ends.
    #[test]
    fn slerp_stays_on_the_short_arc(a in quat(), b in quat(), alpha in 0.0..1.0f64) {
        let pa = RigidPose::new(a, DVec3::ZERO);
        let short = interpolate(&pa, &RigidPose::new(b, DVec3::ZERO), alpha);
        let flipped = interpolate(&pa, &RigidPose::new(-b, DVec3::ZERO), alpha);
        prop_assert!(short.rotation.dot(flipped.rotation).abs() > 1.0 - 1e-9);
        let total = a.angle_between(b);
        let first = a.angle_between(short.rotation);
        prop_assert!((first - alpha * total).abs() < 1e-6, "{} vs {}", first, alpha * total);
    }
}
