//! Gravity and floor: the rotation that takes a source world to the internal
//! z-up world, and the floor height that becomes z = 0 (arkit spec §15).
//!
//! Gravity, in order of preference: an up vector given by the caller; the
//! source world's own definition (ARKit gravity worlds are exactly +y up,
//! z-up worlds are already right); a hint from the parser; and for worlds
//! without gravity (Record3D's first-camera world) the object itself: when a
//! mesh and a rig offset place it, the mesh's up axis at rest is the world's
//! up (a phone strapped to an object is tilted by its mount, the object
//! standing on the floor is not). Only without that, a crude estimate: the
//! mean "image-up" axis (+y of the GL camera) of a handheld capture, which is
//! also computed beside the object's answer to warn when the two disagree. The
//! world is turned by the shortest rotation taking up to +z, so an ARKit
//! world gets exactly `(x, y, z)_zup = (x, -z, y)_yup` and the heading is
//! otherwise left alone.
//!
//! Floor, in order of preference: a height given by the caller; the lowest
//! floor anchor the parser found; otherwise the assumption that the object
//! rests on the floor at the first frame (its lowest vertex becomes z = 0).
//! Heights are measured along the up direction of the source world, which is
//! the z coordinate after the gravity rotation.

use glam::{DQuat, DVec3};

use crate::geometry::{RigidPose, yup_to_zup};
use crate::object::ObjectMesh;
use crate::track::SourceWorld;

/// Below this, the mean camera up axis is too scattered to trust.
const MIN_UP_CONCENTRATION: f64 = 0.5;
/// The object's up and the camera's estimate may differ this much, degrees,
/// before the report warns.
const MAX_UP_DISAGREEMENT_DEG: f64 = 3.0;

/// How the up direction was decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GravityMethod {
    /// Given by the caller ([`crate::capture::CaptureOptions::up`]).
    Given,
    /// The ARKit gravity world: +y is exactly up.
    ArkitGravity,
    /// The source world is already z up.
    AlreadyZUp,
    /// An up direction the pose-log parser found in the files.
    ParserHint,
    /// The mesh's up axis while the object rests, placed in the world by the
    /// rig offset (or by a native object track).
    ObjectAtRest {
        /// When the object was at rest, seconds from the first kept frame.
        time_s: f64,
        /// Angle to the camera image-up estimate, degrees, when there was one.
        camera_disagreement_deg: Option<f64>,
    },
    /// Estimated from the mean camera image-up axis. `concentration` is the
    /// length of that mean (1 = the axis never moved, 0 = no preferred
    /// direction); `x_concentration` is the same for the camera x axis, which
    /// is the vertical one when the phone is held in portrait.
    CameraUpAxis {
        /// Length of the mean camera +y axis, 0..1.
        concentration: f64,
        /// Length of the mean camera x axis, 0..1.
        x_concentration: f64,
    },
}

impl GravityMethod {
    /// A short stable name for reports.
    pub fn name(&self) -> &'static str {
        match self {
            GravityMethod::Given => "given",
            GravityMethod::ArkitGravity => "arkit_gravity",
            GravityMethod::AlreadyZUp => "already_z_up",
            GravityMethod::ParserHint => "parser_hint",
            GravityMethod::ObjectAtRest { .. } => "object_at_rest",
            GravityMethod::CameraUpAxis { .. } => "camera_up_axis_estimate",
        }
    }
}

/// The gravity decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gravity {
    /// How it was decided.
    pub method: GravityMethod,
    /// Unit up direction in the source world.
    pub up_source: DVec3,
    /// Rotation `R_Z_W` taking the source world to the z-up world.
    pub world_to_zup: DQuat,
}

/// Why no up direction could be found.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GravityError {
    /// The given or hinted up vector is zero or not finite.
    #[error("up vector {up:?} ({origin}) is zero or not finite")]
    InvalidUp {
        /// The vector.
        up: [f64; 3],
        /// `given` or `parser hint`.
        origin: &'static str,
    },
    /// The world has no gravity and there are no camera poses to estimate it.
    #[error(
        "the pose log's world is not gravity aligned and has no camera poses to estimate up from; pass an up vector"
    )]
    CannotEstimate,
}

/// The object's testimony about gravity: its mesh up axis in the source
/// world at a frame where it rests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectUp {
    /// The mesh's up axis in the source world (any length but zero).
    pub up: DVec3,
    /// When, seconds from the first kept frame.
    pub time_s: f64,
}

fn checked_up(up: DVec3, origin: &'static str) -> Result<DVec3, GravityError> {
    if !up.is_finite() || up.length() < 1e-9 {
        return Err(GravityError::InvalidUp {
            up: up.to_array(),
            origin,
        });
    }
    Ok(up.normalize())
}

/// What [`resolve_gravity`] may use, besides the world's own definition.
#[derive(Debug, Clone, Copy, Default)]
pub struct GravityEvidence<'a> {
    /// An up vector the caller gave.
    pub given: Option<DVec3>,
    /// An up vector the parser found.
    pub hint: Option<DVec3>,
    /// The object's up at rest ([`ObjectUp`]), when a mesh and an offset (or
    /// object poses) place it.
    pub object: Option<ObjectUp>,
    /// GL-axes camera-to-world poses, when the log has cameras.
    pub camera_poses: Option<&'a [RigidPose]>,
}

/// Decides the up direction of `world`: `given` wins, then a parser `hint`
/// that differs from the world's own up, then the world's own up, then the
/// object at rest, then an estimate from the camera poses.
pub fn resolve_gravity(
    world: SourceWorld,
    evidence: &GravityEvidence<'_>,
) -> Result<Gravity, GravityError> {
    let GravityEvidence {
        given,
        hint,
        object,
        camera_poses,
    } = *evidence;
    let world_default = match world {
        SourceWorld::ArkitGravity => Some((GravityMethod::ArkitGravity, DVec3::Y)),
        SourceWorld::ZUp => Some((GravityMethod::AlreadyZUp, DVec3::Z)),
        SourceWorld::FirstCamera => None,
    };
    let hint = match given {
        Some(_) => None,
        None => hint.map(|up| checked_up(up, "parser hint")).transpose()?,
    };
    // A hint that only restates the world's own up is not a separate source.
    let hint = hint.filter(|h| world_default.is_none_or(|(_, up)| h.dot(up) < 1.0 - 1e-12));
    let (method, up) = match (given, hint, world_default) {
        (Some(up), _, _) => (GravityMethod::Given, checked_up(up, "given")?),
        (None, Some(up), _) => (GravityMethod::ParserHint, up),
        (None, None, Some((GravityMethod::ArkitGravity, _))) => {
            // Exactly the documented boundary rotation, not a numerical arc.
            return Ok(Gravity {
                method: GravityMethod::ArkitGravity,
                up_source: DVec3::Y,
                world_to_zup: yup_to_zup(),
            });
        }
        (None, None, Some(default)) => default,
        (None, None, None) => {
            let camera = camera_poses.and_then(estimate_up);
            match (object, camera) {
                (Some(object), camera) => object_at_rest(object, camera.map(|(_, up)| up))?,
                (None, Some(camera)) => camera,
                (None, None) => return Err(GravityError::CannotEstimate),
            }
        }
    };
    Ok(Gravity {
        method,
        up_source: up,
        world_to_zup: DQuat::from_rotation_arc(up, DVec3::Z),
    })
}

fn object_at_rest(
    object: ObjectUp,
    camera_up: Option<DVec3>,
) -> Result<(GravityMethod, DVec3), GravityError> {
    let up = checked_up(object.up, "object at rest")?;
    let camera_disagreement_deg = camera_up.map(|c| c.dot(up).clamp(-1.0, 1.0).acos().to_degrees());
    Ok((
        GravityMethod::ObjectAtRest {
            time_s: object.time_s,
            camera_disagreement_deg,
        },
        up,
    ))
}

/// The cameras' image-up estimate of up in the source world, unit length.
pub(crate) fn camera_up_estimate(poses: &[RigidPose]) -> Option<DVec3> {
    estimate_up(poses).map(|(_, up)| up)
}

/// The mean camera +y ("image up" in landscape) axis in the world, as the up
/// estimate, with the concentrations of the y and x axes.
fn estimate_up(poses: &[RigidPose]) -> Option<(GravityMethod, DVec3)> {
    let finite: Vec<&RigidPose> = poses.iter().filter(|p| p.rotation.is_finite()).collect();
    if finite.is_empty() {
        return None;
    }
    let n = finite.len() as f64;
    let mean_axis = |axis: DVec3| finite.iter().map(|p| p.rotation * axis).sum::<DVec3>() / n;
    let mean_y = mean_axis(DVec3::Y);
    let concentration = mean_y.length();
    if concentration.is_nan() || concentration <= 1e-9 {
        return None;
    }
    Some((
        GravityMethod::CameraUpAxis {
            concentration,
            x_concentration: mean_axis(DVec3::X).length(),
        },
        mean_y / concentration,
    ))
}

/// Warnings a user should see about a gravity decision.
pub fn gravity_warnings(gravity: &Gravity) -> Vec<String> {
    if let GravityMethod::ObjectAtRest {
        time_s,
        camera_disagreement_deg: Some(angle),
    } = gravity.method
    {
        return (angle > MAX_UP_DISAGREEMENT_DEG)
            .then(|| format!(
                "up taken from the object at rest ({time_s:.2} s) is {angle:.1}° from the camera's image-up estimate: fine for a tilted mount; if the object was not standing upright then, or the rig offset or the mesh up axis (mesh_up) is wrong, fix that or pass an up vector"
            ))
            .into_iter()
            .collect();
    }
    let GravityMethod::CameraUpAxis {
        concentration,
        x_concentration,
    } = gravity.method
    else {
        return Vec::new();
    };
    let mut warnings = vec![format!(
        "up direction ESTIMATED from the mean camera image-up axis (the source world has no gravity); this is crude: pass an up vector if the result is tilted (concentration {concentration:.2})"
    )];
    if concentration < MIN_UP_CONCENTRATION {
        warnings.push(format!(
            "the camera up axis wandered a lot (concentration {concentration:.2} < {MIN_UP_CONCENTRATION}): the up estimate is unreliable"
        ));
    }
    if x_concentration > concentration {
        warnings.push(format!(
            "the camera x axis is more consistently aligned ({x_concentration:.2}) than its y axis ({concentration:.2}): the phone was probably in portrait, so the up estimate is likely wrong by 90°; pass an up vector"
        ));
    }
    warnings
}

/// How the floor height was decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FloorMethod {
    /// Given by the caller.
    Given,
    /// The lowest of the floor anchors the parser found.
    FloorAnchors {
        /// How many anchors there were.
        count: usize,
    },
    /// Assumed: the object rests on the floor at the first frame.
    LowestVertexAtFirstFrame,
}

impl FloorMethod {
    /// A short stable name for reports.
    pub fn name(&self) -> &'static str {
        match self {
            FloorMethod::Given => "given",
            FloorMethod::FloorAnchors { .. } => "floor_anchors",
            FloorMethod::LowestVertexAtFirstFrame => "object_on_floor_at_first_frame",
        }
    }
}

/// The floor decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    /// How it was decided.
    pub method: FloorMethod,
    /// Floor height along up (z of the z-up world before the shift), metres.
    pub height_m: f64,
}

/// Why no floor height could be found.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FloorError {
    /// The given height is not finite.
    #[error("floor height {height} is not finite")]
    InvalidHeight {
        /// The value given.
        height: f64,
    },
    /// The mesh has no vertices to rest on the floor.
    #[error("mesh has no vertices, so the floor cannot be placed under it")]
    EmptyMesh,
}

/// Lowest z of the mesh under the z-up-world object pose.
pub fn lowest_vertex_z(mesh: &ObjectMesh, pose: &RigidPose) -> Option<f64> {
    // Only the z row of R is needed: z = r_z · v + t_z.
    let r_z = pose.rotation.conjugate() * DVec3::Z;
    mesh.vertices
        .iter()
        .map(|v| r_z.dot(v.as_dvec3()))
        .reduce(f64::min)
        .map(|z| z + pose.translation.z)
}

/// Decides the floor height in the z-up world. `first_pose` is the object
/// pose of the first kept frame, already rotated to z up.
pub fn resolve_floor(
    given: Option<f64>,
    anchors: &[f64],
    first_pose: &RigidPose,
    mesh: &ObjectMesh,
) -> Result<Floor, FloorError> {
    if let Some(height) = given {
        if !height.is_finite() {
            return Err(FloorError::InvalidHeight { height });
        }
        return Ok(Floor {
            method: FloorMethod::Given,
            height_m: height,
        });
    }
    let finite: Vec<f64> = anchors.iter().copied().filter(|h| h.is_finite()).collect();
    if let Some(lowest) = finite.iter().copied().reduce(f64::min) {
        return Ok(Floor {
            method: FloorMethod::FloorAnchors {
                count: finite.len(),
            },
            height_m: lowest,
        });
    }
    let lowest = lowest_vertex_z(mesh, first_pose).ok_or(FloorError::EmptyMesh)?;
    Ok(Floor {
        method: FloorMethod::LowestVertexAtFirstFrame,
        height_m: lowest,
    })
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;

    #[test]
    fn arkit_world_uses_the_fixed_y_to_z_rotation() {
        let g = resolve_gravity(SourceWorld::ArkitGravity, &GravityEvidence::default()).unwrap();
        assert_eq!(g.method, GravityMethod::ArkitGravity);
        let p = g.world_to_zup * DVec3::new(1.0, 2.0, 3.0);
        assert!((p - DVec3::new(1.0, -3.0, 2.0)).length() < 1e-12);
        // The shortest-arc rotation for +y agrees with the fixed one.
        let arc = DQuat::from_rotation_arc(DVec3::Y, DVec3::Z);
        assert!((arc.dot(yup_to_zup()).abs() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn first_camera_world_estimates_up_from_a_tilted_handheld_camera() {
        let tilt = DQuat::from_rotation_x(0.3);
        // The camera yaws about the true up while staying upright.
        let true_up = tilt * DVec3::Y;
        let poses: Vec<RigidPose> = (0..50)
            .map(|k| {
                let yaw = DQuat::from_axis_angle(true_up, k as f64 * 0.1);
                RigidPose::new(yaw * tilt, DVec3::ZERO)
            })
            .collect();
        let g = resolve_gravity(
            SourceWorld::FirstCamera,
            &GravityEvidence {
                camera_poses: Some(&poses),
                ..GravityEvidence::default()
            },
        )
        .unwrap();
        assert!((g.up_source - true_up).length() < 1e-9);
        assert!((g.world_to_zup * true_up - DVec3::Z).length() < 1e-9);
        assert_eq!(gravity_warnings(&g).len(), 1);
    }

    #[test]
    fn first_camera_world_takes_up_from_the_object_and_measures_the_camera_against_it() {
        // A camera rolled 12° about its view axis by its mount, turning a
        // little about the true up: its image-up mean is 12° off, the object
        // is exact. (A full turn would average the roll away.)
        let true_up = DQuat::from_rotation_x(0.2) * DVec3::Y;
        let mount = DQuat::from_rotation_z(12f64.to_radians());
        let poses: Vec<RigidPose> = (0..50)
            .map(|k| {
                let yaw = DQuat::from_axis_angle(true_up, k as f64 * 0.002);
                RigidPose::new(yaw * DQuat::from_rotation_x(0.2) * mount, DVec3::ZERO)
            })
            .collect();
        let evidence = GravityEvidence {
            object: Some(ObjectUp {
                up: true_up * 2.0,
                time_s: 0.5,
            }),
            camera_poses: Some(&poses),
            ..GravityEvidence::default()
        };
        let g = resolve_gravity(SourceWorld::FirstCamera, &evidence).unwrap();
        assert!((g.up_source - true_up).length() < 1e-12);
        let GravityMethod::ObjectAtRest {
            time_s,
            camera_disagreement_deg: Some(angle),
        } = g.method
        else {
            panic!("{:?}", g.method);
        };
        assert_eq!(time_s, 0.5);
        assert!((angle - 12.0).abs() < 0.1, "{angle}");
        assert_eq!(g.method.name(), "object_at_rest");
        let warnings = gravity_warnings(&g);
        assert!(
            warnings.len() == 1 && warnings[0].contains("12.0°"),
            "{warnings:?}"
        );
        // A gravity world keeps its own up, whatever the object says.
        let arkit = resolve_gravity(SourceWorld::ArkitGravity, &evidence).unwrap();
        assert_eq!(arkit.method, GravityMethod::ArkitGravity);
    }

    #[test]
    fn first_camera_world_without_cameras_cannot_be_estimated() {
        let err =
            resolve_gravity(SourceWorld::FirstCamera, &GravityEvidence::default()).unwrap_err();
        assert!(matches!(err, GravityError::CannotEstimate));
        let err = resolve_gravity(
            SourceWorld::ZUp,
            &GravityEvidence {
                given: Some(DVec3::ZERO),
                ..GravityEvidence::default()
            },
        )
        .unwrap_err();
        assert!(matches!(err, GravityError::InvalidUp { .. }));
    }

    #[test]
    fn floor_prefers_given_then_anchors_then_lowest_vertex() {
        let mesh = ObjectMesh {
            vertices: vec![Vec3::new(0.0, 0.0, -0.2), Vec3::new(0.0, 0.0, 0.5)],
            faces: vec![[0, 1, 1]],
        };
        let pose = RigidPose::new(DQuat::IDENTITY, DVec3::new(0.0, 0.0, 1.0));
        let f = resolve_floor(Some(0.3), &[0.1], &pose, &mesh).unwrap();
        assert_eq!((f.method, f.height_m), (FloorMethod::Given, 0.3));
        let f = resolve_floor(None, &[0.1, f64::NAN, -0.4], &pose, &mesh).unwrap();
        assert_eq!(f.method, FloorMethod::FloorAnchors { count: 2 });
        assert_eq!(f.height_m, -0.4);
        let f = resolve_floor(None, &[], &pose, &mesh).unwrap();
        assert_eq!(f.method, FloorMethod::LowestVertexAtFirstFrame);
        assert!((f.height_m - 0.8).abs() < 1e-6);
        // Upside down, the other vertex is lowest.
        let flipped = RigidPose::new(
            DQuat::from_rotation_x(std::f64::consts::PI),
            pose.translation,
        );
        assert!((lowest_vertex_z(&mesh, &flipped).unwrap() - 0.5).abs() < 1e-6);
    }
}
