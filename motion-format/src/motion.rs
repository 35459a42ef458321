//! [`HumanMotion`]: what synthesis produces and every exporter consumes, with
//! the constructors that keep its channels consistent.

use glam::{Quat, Vec3};

use crate::error::MotionError;
use crate::skeleton::{JOINT_COUNT, ROTATED_JOINT_COUNT, Skeleton, global_to_local};

/// Per-frame hand-object contact labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HandContact {
    /// The left palm touches the object.
    pub left: bool,
    /// The right palm touches the object.
    pub right: bool,
}

/// Where a motion came from, echoed into every file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MotionMetadata {
    /// Model bundle id (e.g. `omomo-default-v1`).
    pub model_id: String,
    /// Index of this sample among the samples of one request.
    pub sample_index: u32,
    /// The synthesis options as given (sampler, steps, seed, contact mode…).
    pub options: serde_json::Value,
}

/// The moving object, as plain data for exporters.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectAnimation {
    /// Object name for the file (node name in GLB).
    pub name: String,
    /// Object-to-world rotation per frame (internal z-up frame).
    pub rotations: Vec<Quat>,
    /// Object-to-world translation per frame, metres.
    pub translations: Vec<Vec3>,
    /// Mesh vertices in the object frame, metres.
    pub vertices: Vec<Vec3>,
    /// Triangles.
    pub faces: Vec<[u32; 3]>,
}

impl ObjectAnimation {
    /// Checks that the object has `frame_count` poses, finite values and
    /// faces that only use existing vertices.
    pub fn validate(&self, frame_count: usize) -> Result<(), MotionError> {
        check_len("object.rotations", frame_count, self.rotations.len())?;
        check_len("object.translations", frame_count, self.translations.len())?;
        check_finite(
            "object.rotations",
            self.rotations.iter().map(|q| q.is_finite()),
        )?;
        check_finite(
            "object.translations",
            self.translations.iter().map(|v| v.is_finite()),
        )?;
        check_unit(
            "object.rotations",
            self.rotations.iter().map(std::slice::from_ref),
        )?;
        check_finite(
            "object.vertices",
            self.vertices.iter().map(|v| v.is_finite()),
        )?;
        let vertex_count = self.vertices.len();
        for (face, tri) in self.faces.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= vertex_count) {
                return Err(MotionError::FaceIndexOutOfRange {
                    face,
                    index,
                    vertex_count,
                });
            }
        }
        Ok(())
    }
}

/// A synthesized (or loaded) human motion at a fixed frame rate, internal
/// z-up frame.
///
/// Invariant: every per-frame vector has the same length, [`Self::frame_count`].
/// The constructors ([`Self::from_local`], [`Self::from_global`],
/// [`Self::from_global_rotations`]) establish it; [`Self::validate`] checks a
/// motion built by hand, and every writer calls it first.
#[derive(Debug, Clone, PartialEq)]
pub struct HumanMotion {
    /// Frames per second.
    pub fps: f32,
    /// The body the motion is expressed on.
    pub skeleton: Skeleton,
    /// World joint positions per frame.
    pub joint_positions: Vec<[Vec3; JOINT_COUNT]>,
    /// Global (world) joint rotations per frame.
    pub global_rotations: Vec<[Quat; ROTATED_JOINT_COUNT]>,
    /// Local joint rotations (relative to the parent) per frame; the root's is
    /// its global rotation.
    pub local_rotations: Vec<[Quat; ROTATED_JOINT_COUNT]>,
    /// Root (pelvis) world position per frame.
    pub root_translation: Vec<Vec3>,
    /// Contact labels per frame.
    pub contacts: Vec<HandContact>,
    /// The object moved, when known.
    pub object: Option<ObjectAnimation>,
    /// Provenance.
    pub metadata: MotionMetadata,
}

impl HumanMotion {
    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.joint_positions.len()
    }

    /// Duration in seconds (`frame_count / fps`).
    pub fn duration_s(&self) -> f32 {
        self.frame_count() as f32 / self.fps
    }

    /// A motion from the root (pelvis) world position and the local joint
    /// rotations of every frame; positions and global rotations come from
    /// [`Skeleton::fk`]. Contacts start all false, there is no object and the
    /// metadata is empty (see the `with_*` methods).
    pub fn from_local(
        fps: f32,
        skeleton: Skeleton,
        root_translation: Vec<Vec3>,
        local_rotations: Vec<[Quat; ROTATED_JOINT_COUNT]>,
    ) -> Result<Self, MotionError> {
        check_fps(fps)?;
        let frames = root_translation.len();
        check_len("local_rotations", frames, local_rotations.len())?;
        let mut joint_positions = Vec::with_capacity(frames);
        let mut global_rotations = Vec::with_capacity(frames);
        for (root, local) in root_translation.iter().zip(&local_rotations) {
            let (pos, global) = skeleton.fk(*root, local);
            joint_positions.push(pos);
            global_rotations.push(global);
        }
        let motion = Self {
            fps,
            skeleton,
            joint_positions,
            global_rotations,
            local_rotations,
            root_translation,
            contacts: vec![HandContact::default(); frames],
            object: None,
            metadata: MotionMetadata::default(),
        };
        motion.validate()?;
        Ok(motion)
    }

    /// A motion from world joint positions and global joint rotations, as the
    /// stage-2 denoiser predicts them. Local rotations are derived from the
    /// globals ([`global_to_local`]) and the root translation is joint 0's
    /// position; the given positions are kept as they are (they need not
    /// agree exactly with FK of the rotations).
    pub fn from_global(
        fps: f32,
        skeleton: Skeleton,
        joint_positions: Vec<[Vec3; JOINT_COUNT]>,
        global_rotations: Vec<[Quat; ROTATED_JOINT_COUNT]>,
    ) -> Result<Self, MotionError> {
        check_fps(fps)?;
        let frames = joint_positions.len();
        check_len("global_rotations", frames, global_rotations.len())?;
        let local_rotations = global_rotations.iter().map(global_to_local).collect();
        let root_translation = joint_positions.iter().map(|p| p[0]).collect();
        let motion = Self {
            fps,
            skeleton,
            joint_positions,
            global_rotations,
            local_rotations,
            root_translation,
            contacts: vec![HandContact::default(); frames],
            object: None,
            metadata: MotionMetadata::default(),
        };
        motion.validate()?;
        Ok(motion)
    }

    /// A motion from the root world position and the global joint rotations
    /// only: the other joint positions come from the skeleton by FK. This is
    /// how the reference rebuilds its meshes (it ignores the predicted
    /// non-root positions, `shared/spec/omomo.md` §6).
    pub fn from_global_rotations(
        fps: f32,
        skeleton: Skeleton,
        root_translation: Vec<Vec3>,
        global_rotations: Vec<[Quat; ROTATED_JOINT_COUNT]>,
    ) -> Result<Self, MotionError> {
        let frames = root_translation.len();
        check_len("global_rotations", frames, global_rotations.len())?;
        let joint_positions = root_translation
            .iter()
            .zip(&global_rotations)
            .map(|(root, global)| skeleton.positions_from_global(*root, global))
            .collect();
        Self::from_global(fps, skeleton, joint_positions, global_rotations)
    }

    /// Replaces the contact labels (one per frame).
    pub fn with_contacts(mut self, contacts: Vec<HandContact>) -> Result<Self, MotionError> {
        check_len("contacts", self.frame_count(), contacts.len())?;
        self.contacts = contacts;
        Ok(self)
    }

    /// Attaches the moved object (one pose per frame).
    pub fn with_object(mut self, object: ObjectAnimation) -> Result<Self, MotionError> {
        object.validate(self.frame_count())?;
        self.object = Some(object);
        Ok(self)
    }

    /// Replaces the provenance.
    pub fn with_metadata(mut self, metadata: MotionMetadata) -> Self {
        self.metadata = metadata;
        self
    }

    /// Checks the invariant (equal lengths), a positive frame rate and that
    /// every value is finite.
    pub fn validate(&self) -> Result<(), MotionError> {
        check_fps(self.fps)?;
        let frames = self.frame_count();
        check_len("global_rotations", frames, self.global_rotations.len())?;
        check_len("local_rotations", frames, self.local_rotations.len())?;
        check_len("root_translation", frames, self.root_translation.len())?;
        check_len("contacts", frames, self.contacts.len())?;
        check_finite(
            "skeleton.rest_offsets",
            self.skeleton.rest_offsets.iter().map(|v| v.is_finite()),
        )?;
        check_finite(
            "joint_positions",
            self.joint_positions
                .iter()
                .map(|f| f.iter().all(|v| v.is_finite())),
        )?;
        check_finite(
            "global_rotations",
            self.global_rotations
                .iter()
                .map(|f| f.iter().all(|q| q.is_finite())),
        )?;
        check_finite(
            "local_rotations",
            self.local_rotations
                .iter()
                .map(|f| f.iter().all(|q| q.is_finite())),
        )?;
        check_finite(
            "root_translation",
            self.root_translation.iter().map(|v| v.is_finite()),
        )?;
        check_unit(
            "global_rotations",
            self.global_rotations.iter().map(|f| f.as_slice()),
        )?;
        check_unit(
            "local_rotations",
            self.local_rotations.iter().map(|f| f.as_slice()),
        )?;
        if let Some(object) = &self.object {
            object.validate(frames)?;
        }
        Ok(())
    }
}

fn check_fps(fps: f32) -> Result<(), MotionError> {
    if fps.is_finite() && fps > 0.0 {
        Ok(())
    } else {
        Err(MotionError::InvalidFps { fps })
    }
}

fn check_len(field: &'static str, expected: usize, found: usize) -> Result<(), MotionError> {
    if expected == found {
        Ok(())
    } else {
        Err(MotionError::LengthMismatch {
            field,
            expected,
            found,
        })
    }
}

/// Rotations must be unit quaternions up to rounding (files store them with
/// 5 decimals); a zero or wildly scaled quaternion is not a rotation.
fn check_unit<'a>(
    field: &'static str,
    frames: impl Iterator<Item = &'a [Quat]>,
) -> Result<(), MotionError> {
    for (frame, rotations) in frames.enumerate() {
        if let Some(q) = rotations.iter().find(|q| (q.length() - 1.0).abs() > 0.1) {
            return Err(MotionError::NotUnitQuaternion {
                field,
                frame,
                norm: q.length(),
            });
        }
    }
    Ok(())
}

fn check_finite(
    field: &'static str,
    mut finite: impl Iterator<Item = bool>,
) -> Result<(), MotionError> {
    match finite.position(|ok| !ok) {
        Some(frame) => Err(MotionError::NonFinite { field, frame }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_local_and_from_global_agree() {
        let body = Skeleton::default_body();
        let mut local = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
        local[0] = Quat::from_rotation_z(0.4);
        local[4] = Quat::from_rotation_x(0.7);
        local[18] = Quat::from_rotation_y(-0.3);
        let root = vec![Vec3::new(0.1, 0.2, 0.9); 3];
        let a = HumanMotion::from_local(30.0, body.clone(), root.clone(), vec![local; 3]).unwrap();
        let b = HumanMotion::from_global_rotations(30.0, body, root, a.global_rotations.clone())
            .unwrap();
        for (pa, pb) in a.joint_positions[2].iter().zip(b.joint_positions[2].iter()) {
            assert!((*pa - *pb).length() < 1e-6);
        }
        for (qa, qb) in a.local_rotations[1].iter().zip(b.local_rotations[1].iter()) {
            assert!(qa.dot(*qb).abs() > 1.0 - 1e-6);
        }
    }

    #[test]
    fn mismatched_lengths_are_errors() {
        let body = Skeleton::default_body();
        let err = HumanMotion::from_local(
            30.0,
            body.clone(),
            vec![Vec3::ZERO; 4],
            vec![[Quat::IDENTITY; ROTATED_JOINT_COUNT]; 3],
        )
        .unwrap_err();
        assert!(matches!(
            err,
            MotionError::LengthMismatch {
                field: "local_rotations",
                expected: 4,
                found: 3
            }
        ));
        let motion = HumanMotion::from_local(
            30.0,
            body,
            vec![Vec3::ZERO; 2],
            vec![[Quat::IDENTITY; ROTATED_JOINT_COUNT]; 2],
        )
        .unwrap();
        assert!(
            motion
                .clone()
                .with_contacts(vec![HandContact::default()])
                .is_err()
        );
        let object = ObjectAnimation {
            name: "box".into(),
            rotations: vec![Quat::IDENTITY; 2],
            translations: vec![Vec3::ZERO; 2],
            vertices: vec![Vec3::ZERO; 3],
            faces: vec![[0, 1, 3]],
        };
        assert!(matches!(
            motion.with_object(object).unwrap_err(),
            MotionError::FaceIndexOutOfRange {
                face: 0,
                index: 3,
                vertex_count: 3
            }
        ));
    }

    #[test]
    fn bad_fps_and_nan_are_errors() {
        let body = Skeleton::default_body();
        let frames = vec![[Quat::IDENTITY; ROTATED_JOINT_COUNT]; 1];
        assert!(
            HumanMotion::from_local(0.0, body.clone(), vec![Vec3::ZERO], frames.clone()).is_err()
        );
        let err = HumanMotion::from_local(30.0, body.clone(), vec![Vec3::NAN], frames).unwrap_err();
        assert!(matches!(err, MotionError::NonFinite { frame: 0, .. }));
        let mut zero = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
        zero[3] = Quat::from_xyzw(0.0, 0.0, 0.0, 0.0);
        let err = HumanMotion::from_local(30.0, body, vec![Vec3::ZERO], vec![zero]).unwrap_err();
        assert!(
            matches!(err, MotionError::NotUnitQuaternion { frame: 0, .. }),
            "{err}"
        );
    }
}
