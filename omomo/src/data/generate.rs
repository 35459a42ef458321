//! The generator's entry points: one [`InteractionSequence`] from a
//! [`SequenceSpec`], and whole datasets from a [`GeneratorConfig`].
//!
//! Everything is a pure function of the spec's seed (plus the mocap library),
//! so a dataset can be regenerated instead of stored.

use std::path::Path;

use capture_format::{ObjectMesh, ObjectTrack, RigidPose, TrackSegment};
use glam::{DQuat, DVec3, Quat};
use motion_format::{HumanMotion, ObjectAnimation, Skeleton};

use super::DataError;
use super::animate::{BodyDims, animate};
use super::gait::MotionDatabase;
use super::mocap::{MocapClip, SourceMotion, augment, retarget};
use super::objects::{ObjectKind, ObjectModel, generate_object};
use super::pcg::Pcg32;
use super::verbs::{Verb, script};

/// Frame rate of generated sequences (the model's rate).
pub const GENERATED_FPS: f32 = 30.0;

/// BVH clips of `shared/data/mocap` used for gait, relative to that folder:
/// CMU subject 131 (start/walk/stop) and subject 01 (playground; only its
/// upright, grounded stretches survive retargeting).
pub const DEFAULT_MOCAP_CLIPS: [&str; 4] = [
    "cmu_bvh/131_01.bvh",
    "cmu_bvh/131_02.bvh",
    "cmu_bvh/01_01.bvh",
    "cmu_bvh/01_03.bvh",
];

/// What to generate for one sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SequenceSpec {
    /// Seed of everything random in the sequence.
    pub seed: u64,
    /// Object family.
    pub kind: ObjectKind,
    /// Interaction.
    pub verb: Verb,
    /// Stature of the person, metres.
    pub height_m: f32,
}

/// A generated interaction: object, its motion, the person and the labels.
#[derive(Debug, Clone, PartialEq)]
pub struct InteractionSequence {
    /// What was asked for.
    pub spec: SequenceSpec,
    /// The object as authored (mesh and grasps in the authoring frame, the
    /// person approaching its −y side).
    pub object: ObjectModel,
    /// The mesh as delivered with `track`: the authoring mesh turned about z
    /// by a random angle, so that the object's own axes say nothing about
    /// where the person is (a captured mesh's axes are arbitrary too).
    pub mesh: ObjectMesh,
    /// Object-to-world poses of `mesh` at 30 fps, one segment.
    pub track: ObjectTrack,
    /// The person at 30 fps; `contacts` are the ground-truth hand contacts
    /// and `object` holds the same poses as `track` with the mesh.
    pub motion: HumanMotion,
}

/// A source of gait: retargeted, augmented mocap.
#[derive(Debug, Clone)]
pub struct Generator {
    db: MotionDatabase,
}

/// Converts a BVH clip (y up, any unit) to a z-up [`SourceMotion`].
pub fn source_from_bvh(
    name: &str,
    clip: &motion_format::BvhClip,
) -> Result<SourceMotion, DataError> {
    let frames = (0..clip.frames.len())
        .map(|f| {
            clip.world_positions(f).map(|ps| {
                ps.into_iter()
                    .map(motion_format::rotation::y_up_to_z_up)
                    .collect()
            })
        })
        .collect::<Result<Vec<Vec<_>>, _>>()
        .map_err(|source| DataError::Mocap {
            path: name.into(),
            source,
        })?;
    Ok(SourceMotion {
        name: name.to_string(),
        fps: clip.fps(),
        joint_names: clip.joints.iter().map(|j| j.name.clone()).collect(),
        frames,
    })
}

impl Generator {
    /// A generator over already retargeted clips (mirrored and reversed
    /// copies are added here).
    pub fn from_clips(clips: &[MocapClip]) -> Result<Self, DataError> {
        let db = MotionDatabase::new(augment(clips));
        if db.is_empty() {
            return Err(DataError::NoMocap);
        }
        Ok(Self { db })
    }

    /// Retargets `sources` onto the default body and builds the database.
    pub fn from_sources(sources: &[SourceMotion]) -> Result<Self, DataError> {
        let body = Skeleton::default_body();
        let mut clips = Vec::new();
        for s in sources {
            clips.extend(retarget(s, &body)?);
        }
        Self::from_clips(&clips)
    }

    /// Loads [`DEFAULT_MOCAP_CLIPS`] from `mocap_dir` (the
    /// `shared/data/mocap` folder).
    pub fn from_mocap_dir(mocap_dir: &Path) -> Result<Self, DataError> {
        let mut sources = Vec::new();
        for rel in DEFAULT_MOCAP_CLIPS {
            let path = mocap_dir.join(rel);
            let bytes = std::fs::read(&path).map_err(|source| DataError::Io {
                path: path.clone(),
                source,
            })?;
            let clip = motion_format::read_bvh(&bytes).map_err(|source| DataError::Mocap {
                path: path.clone(),
                source,
            })?;
            sources.push(source_from_bvh(rel, &clip)?);
        }
        Self::from_sources(&sources)
    }

    /// The gait database.
    pub fn database(&self) -> &MotionDatabase {
        &self.db
    }

    /// Generates one sequence; `Ok(None)` when this body cannot perform the
    /// verb on the drawn object (out of reach).
    pub fn sequence(&self, spec: SequenceSpec) -> Result<Option<InteractionSequence>, DataError> {
        let mut rng = Pcg32::new(spec.seed, 0x0e0e);
        let object = generate_object(spec.kind, &mut rng.fork(1));
        let skeleton = body(spec.height_m, &mut rng.fork(2))?;
        let dims = BodyDims::of(&skeleton);
        let Some(goals) = script(spec.verb, &object, &dims, &mut rng.fork(3), GENERATED_FPS) else {
            return Ok(None);
        };
        let motion = animate(&skeleton, &goals, &self.db, GENERATED_FPS)?;
        // Reject draws where the hands could not reach what the script
        // holds: the object would move untouched.
        let planned = goals
            .iter()
            .flat_map(|g| g.hands)
            .filter(|h| h.attached)
            .count();
        let achieved = motion
            .contacts
            .iter()
            .map(|c| c.left as usize + c.right as usize)
            .sum::<usize>();
        if planned == 0 || (achieved as f32) < 0.97 * planned as f32 {
            return Ok(None);
        }
        // World vertices are unchanged: v_world = q·v + t = (q·Rz(φ))·(Rz(−φ)·v) + t.
        let frame_yaw = rng
            .fork(4)
            .range(-std::f32::consts::PI, std::f32::consts::PI);
        let unturn = Quat::from_rotation_z(-frame_yaw);
        let mesh = ObjectMesh {
            vertices: object.mesh.vertices.iter().map(|v| unturn * *v).collect(),
            faces: object.mesh.faces.clone(),
        };
        let rotations: Vec<Quat> = goals
            .iter()
            .map(|g| (g.object.rotation * Quat::from_rotation_z(frame_yaw)).normalize())
            .collect();
        let poses: Vec<RigidPose> = goals
            .iter()
            .zip(&rotations)
            .map(|(g, q)| {
                RigidPose::new(
                    DQuat::from_xyzw(q.x as f64, q.y as f64, q.z as f64, q.w as f64).normalize(),
                    DVec3::new(
                        g.object.translation.x as f64,
                        g.object.translation.y as f64,
                        g.object.translation.z as f64,
                    ),
                )
            })
            .collect();
        let track = ObjectTrack {
            fps: GENERATED_FPS as f64,
            segments: vec![TrackSegment {
                start_time_s: 0.0,
                poses,
            }],
        };
        let animation = ObjectAnimation {
            name: spec.kind.name().to_string(),
            rotations,
            translations: goals.iter().map(|g| g.object.translation).collect(),
            vertices: mesh.vertices.clone(),
            faces: mesh.faces.clone(),
        };
        let motion = motion.with_object(animation)?;
        Ok(Some(InteractionSequence {
            spec,
            object,
            mesh,
            track,
            motion,
        }))
    }

    /// Generates `config.sequences` sequences (skipping infeasible draws,
    /// retrying with another verb up to four times).
    ///
    /// Then `config.augment_sequences` more of the augmentation families
    /// ([`ObjectKind::AUGMENT`], in turn, each verb in turn, up to 16 shapes
    /// drawn until one suits it), numbered after the others: the first
    /// `config.sequences` are the same with or without them.
    pub fn dataset(&self, config: &GeneratorConfig) -> Result<Vec<InteractionSequence>, DataError> {
        config.validate()?;
        let total = config.sequences + config.augment_sequences;
        let mut out = Vec::with_capacity(total);
        for i in 0..total {
            let mut rng = Pcg32::new(config.seed, i as u64);
            let kind = match i.checked_sub(config.sequences) {
                None => config.kinds[i % config.kinds.len()],
                Some(j) => ObjectKind::AUGMENT[j % ObjectKind::AUGMENT.len()],
            };
            let height = rng.range(config.height_range.0, config.height_range.1);
            // Augmentation covers the verbs evenly (the families' own mix
            // is uneven: few drags and overhead lifts), redrawing the shape
            // until one suits the verb; the others draw among the verbs
            // their family affords.
            let augment_verb = i
                .checked_sub(config.sequences)
                .map(|j| Verb::ALL[j % Verb::ALL.len()]);
            let verbs: Vec<Verb> = if augment_verb.is_some() {
                Vec::new()
            } else {
                let probe = generate_object(kind, &mut Pcg32::new(0, 0));
                Verb::ALL
                    .into_iter()
                    .filter(|v| v.applies_to(&probe))
                    .collect()
            };
            let attempts = if augment_verb.is_some() { 16 } else { 5 };
            for attempt in 0..attempts {
                let verb = augment_verb.unwrap_or_else(|| verbs[rng.index(verbs.len())]);
                let spec = SequenceSpec {
                    seed: config
                        .seed
                        .wrapping_mul(1_000_003)
                        .wrapping_add(i as u64 * 16 + attempt),
                    kind,
                    verb,
                    height_m: height,
                };
                if let Some(seq) = self.sequence(spec)? {
                    out.push(seq);
                    break;
                }
            }
        }
        Ok(out)
    }
}

/// How many sequences of which objects and bodies to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratorConfig {
    /// Number of sequences.
    pub sequences: usize,
    /// Base seed.
    pub seed: u64,
    /// Object families, used in turn.
    pub kinds: Vec<ObjectKind>,
    /// Range of statures, metres.
    pub height_range: (f32, f32),
    /// Extra training-only sequences of the augmentation families
    /// ([`ObjectKind::AUGMENT`]), after the `sequences`.
    pub augment_sequences: usize,
}

impl Default for GeneratorConfig {
    fn default() -> Self {
        Self {
            sequences: 200,
            seed: 1,
            kinds: ObjectKind::ALL.to_vec(),
            height_range: (1.55, 1.95),
            augment_sequences: 0,
        }
    }
}

impl GeneratorConfig {
    fn validate(&self) -> Result<(), DataError> {
        if self.kinds.is_empty() {
            return Err(DataError::InvalidConfig {
                field: "kinds",
                reason: "at least one object kind is needed".into(),
            });
        }
        let (lo, hi) = self.height_range;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.5 && hi >= lo && hi < 2.5) {
            return Err(DataError::InvalidConfig {
                field: "height_range",
                reason: format!("expected 0.5 < min <= max < 2.5 m, got {lo}..{hi}"),
            });
        }
        Ok(())
    }
}

/// A body of stature `height_m` with ±4 % random leg, arm and shoulder
/// proportions, standing with its foot joints 2 cm (scaled) above the floor.
pub fn body(height_m: f32, rng: &mut Pcg32) -> Result<Skeleton, DataError> {
    let mut sk = Skeleton::scaled(height_m)?;
    let (leg, arm, width) = (
        1.0 + rng.range(-0.04, 0.04),
        1.0 + rng.range(-0.04, 0.04),
        1.0 + rng.range(-0.06, 0.06),
    );
    for j in [4, 5, 7, 8] {
        sk.rest_offsets[j] *= leg;
    }
    for j in [18, 19, 20, 21] {
        sk.rest_offsets[j] *= arm;
    }
    for j in [13, 14, 16, 17] {
        sk.rest_offsets[j].x *= width;
    }
    let rest = sk.rest_positions();
    let lowest = rest[10].z.min(rest[11].z);
    sk.rest_offsets[0].z += 0.02 * height_m / motion_format::skeleton::DEFAULT_STATURE_M - lowest;
    Ok(sk)
}
