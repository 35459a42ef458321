//! Basis point set (BPS) features of a moving rigid mesh: the stage-1
//! condition of OMOMO.
//!
//! **Basis.** [`BpsBasis::reference`] rebuilds the released
//! `manip/data/bps.pt`: 1024 points uniform in a ball of radius 1 m, exactly
//! as `bps_torch.tools.sample_sphere_uniform(n_points=1024, n_dims=3,
//! radius=1.0, random_seed=13)` draws them with numpy's legacy generator
//! ([`crate::rng`]): `normal(size=[1024, 3])` in row-major order, each row
//! scaled to unit length, then `uniform(size=[1024, 1])`, radius `u^(1/3)`.
//! The computation runs in f64 like numpy and is rounded to f32 once, as
//! `bps.pt` stores it.
//!
//! **Encoding** (`compute_object_geo_bps` in the reference). Per frame `t`
//! with object pose `(R_t, t_t)`:
//! - the mesh is moved, `x_i = R_t v_i + t_t`, and its centroid `c_t` is the
//!   mean of the moved vertices;
//! - the basis is translated to the centroid, **not rotated**: `b'_j = b_j + c_t`,
//!   so the features carry the object's shape and its world orientation;
//! - feature `j` is `x_nn(j) - b'_j`, the delta from the basis point to its
//!   nearest vertex (all vertices, no sampling), in metres;
//! - the 1024 deltas are flattened point-major: `[j0x, j0y, j0z, j1x, ...]`,
//!   3072 floats per frame.
//!
//! **Nearest neighbour with one tree.** Rigid motion preserves distances, so
//! the nearest moved vertex of `b'_j` is the nearest rest vertex of the basis
//! point mapped back into the object frame, `R_t^T (b'_j - t_t)`. With the
//! rest vertices centred on their mean `m` (so `c_t = R_t m + t_t`) this is
//! `q_j = R_t^T b_j` against the centred vertices `v_i - m`, and the feature
//! is `R_t (v_nn - m) - b_j`. [`BpsEncoder`] therefore builds a single
//! nearest-neighbour tree on the centred rest mesh and reuses it for every
//! frame; the translation never enters the arithmetic, which also keeps f32
//! precision independent of how far the object is from the origin. The tree
//! keeps tight node boxes (see `bps/tree.rs` for why a plain k-d tree such as
//! kiddo's is slow on far queries), and each basis point's search starts from
//! its answer in the previous frame, which is nearly right when the object
//! moves smoothly. Work is split over basis points (each chunk walks the
//! frames in order). Results equal a per-frame brute-force search up to
//! exact ties (the same distance to two vertices, where either vertex is a
//! valid answer); [`encode_frames_brute_force`] is that independent search.
//!
//! Not covered: the reference's per-frame object scale (our tracks are
//! rigid) and two-part objects (mop, vacuum), which a caller merges into one
//! vertex set before encoding.

pub(crate) mod tree;

use glam::{DVec3, Mat3, Quat, Vec3};
use rayon::prelude::*;

use crate::rng::LegacyRandomState;
use tree::NearestTree;

/// Number of basis points of the reference model.
pub const REFERENCE_POINT_COUNT: usize = 1024;
/// Radius of the reference basis ball, metres.
pub const REFERENCE_RADIUS: f64 = 1.0;
/// numpy seed of the reference basis (`sample_sphere_uniform`'s default).
pub const REFERENCE_SEED: u32 = 13;
/// Features per frame of the reference model (1024 points × 3).
pub const REFERENCE_FEATURE_DIM: usize = REFERENCE_POINT_COUNT * 3;

/// Basis points per parallel work item.
const POINTS_PER_TASK: usize = 64;

/// Errors of BPS construction and encoding.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BpsError {
    /// A basis needs at least one point.
    #[error("bps basis has no points")]
    EmptyBasis,
    /// A basis point is NaN or infinite.
    #[error("bps basis point {index} is not finite: {point:?}")]
    NonFiniteBasisPoint {
        /// Index of the point.
        index: usize,
        /// Its value.
        point: [f32; 3],
    },
    /// The mesh to encode has no vertices.
    #[error("object mesh has no vertices to encode")]
    EmptyMesh,
    /// The mesh has more vertices than the tree can index.
    #[error("object mesh has {count} vertices, more than the {max} the encoder indexes")]
    TooManyVertices {
        /// Vertex count of the mesh.
        count: usize,
        /// The largest supported count.
        max: usize,
    },
    /// A mesh vertex is NaN or infinite.
    #[error("object mesh vertex {index} is not finite: {vertex:?}")]
    NonFiniteVertex {
        /// Index of the vertex.
        index: usize,
        /// Its value.
        vertex: [f32; 3],
    },
    /// An object pose has a NaN/infinite component or a zero quaternion.
    #[error(
        "object pose of frame {frame} is not a finite rigid transform (rotation {rotation:?}, translation {translation:?})"
    )]
    InvalidPose {
        /// Frame index within the encoded sequence.
        frame: usize,
        /// The rotation as given (x, y, z, w).
        rotation: [f32; 4],
        /// The translation as given.
        translation: [f32; 3],
    },
}

/// A set of basis points around the origin, metres.
#[derive(Debug, Clone, PartialEq)]
pub struct BpsBasis {
    points: Vec<Vec3>,
}

impl BpsBasis {
    /// The released basis of OMOMO (`manip/data/bps.pt`): 1024 points, seed
    /// 13, radius 1 m.
    pub fn reference() -> Self {
        Self::sample_ball_uniform(REFERENCE_POINT_COUNT, REFERENCE_RADIUS, REFERENCE_SEED)
    }

    /// `bps_torch.tools.sample_sphere_uniform(n_points, 3, radius, seed)`:
    /// uniform points in a ball, reproduced from numpy's legacy stream.
    pub fn sample_ball_uniform(n_points: usize, radius: f64, seed: u32) -> Self {
        let mut rng = LegacyRandomState::seed(seed);
        // [n_points, 3], drawn row-major like `normal(size=[n, 3])`.
        let directions: Vec<DVec3> = (0..n_points)
            .map(|_| {
                let x = rng.standard_normal();
                let y = rng.standard_normal();
                let z = rng.standard_normal();
                let v = DVec3::new(x, y, z);
                // numpy: sqrt(sum(square(x))) summed left to right.
                v / ((x * x + y * y) + z * z).sqrt()
            })
            .collect();
        let points = directions
            .into_iter()
            .map(|unit| {
                let u = rng.uniform(0.0, 1.0).powf(1.0 / 3.0);
                (radius * unit * u).as_vec3()
            })
            .collect();
        Self { points }
    }

    /// A basis from explicit points (e.g. loaded from a model bundle).
    pub fn from_points(points: Vec<Vec3>) -> Result<Self, BpsError> {
        if points.is_empty() {
            return Err(BpsError::EmptyBasis);
        }
        if let Some((index, p)) = points.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(BpsError::NonFiniteBasisPoint {
                index,
                point: p.to_array(),
            });
        }
        Ok(Self { points })
    }

    /// The points, metres.
    pub fn points(&self) -> &[Vec3] {
        &self.points
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the basis has no points (never true for a constructed basis
    /// unless `sample_ball_uniform` was asked for zero points).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Floats per frame of the encoded features (`3 * len`).
    pub fn feature_dim(&self) -> usize {
        3 * self.points.len()
    }
}

/// BPS features of a sequence of frames.
#[derive(Debug, Clone, PartialEq)]
pub struct BpsFeatures {
    /// Floats per frame (3 × basis points).
    pub feature_dim: usize,
    /// Mesh centroid (mean of the moved vertices) per frame, metres. `[T]`
    pub centroids: Vec<Vec3>,
    /// Deltas `x_nn - b'` per frame, point-major. `[T, feature_dim]`
    pub features: Vec<f32>,
}

impl BpsFeatures {
    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.centroids.len()
    }

    /// The `feature_dim` floats of frame `t`; `None` past the end.
    pub fn frame(&self, t: usize) -> Option<&[f32]> {
        let start = t.checked_mul(self.feature_dim)?;
        self.features.get(start..start + self.feature_dim)
    }
}

/// Encodes a fixed mesh under any number of poses with one k-d tree.
#[derive(Debug)]
pub struct BpsEncoder {
    basis: BpsBasis,
    /// Rest vertices minus their mean. `[Nv]`
    centred_vertices: Vec<Vec3>,
    /// Mean of the rest vertices, object frame.
    rest_centroid: Vec3,
    tree: NearestTree,
}

impl BpsEncoder {
    /// Builds the tree on `rest_vertices` (object frame, metres).
    pub fn new(basis: &BpsBasis, rest_vertices: &[Vec3]) -> Result<Self, BpsError> {
        if basis.is_empty() {
            return Err(BpsError::EmptyBasis);
        }
        let rest_centroid = checked_mean(rest_vertices)?;
        let centred_vertices: Vec<Vec3> =
            rest_vertices.iter().map(|v| *v - rest_centroid).collect();
        let tree = NearestTree::new(&centred_vertices);
        Ok(Self {
            basis: basis.clone(),
            centred_vertices,
            rest_centroid,
            tree,
        })
    }

    /// The basis this encoder uses.
    pub fn basis(&self) -> &BpsBasis {
        &self.basis
    }

    /// Mean of the rest vertices in the object frame.
    pub fn rest_centroid(&self) -> Vec3 {
        self.rest_centroid
    }

    /// Encodes every pose (object-to-world rotation, translation).
    pub fn encode(&self, poses: &[(Quat, Vec3)]) -> Result<BpsFeatures, BpsError> {
        let rotations = validated_rotations(poses)?;
        let dim = self.basis.feature_dim();
        let frames = poses.len();
        // Per task: its points' deltas for every frame. `[frames, chunk * 3]`
        let chunks: Vec<Vec<f32>> = self
            .basis
            .points
            .par_chunks(POINTS_PER_TASK)
            .map(|chunk| self.encode_points(chunk, &rotations))
            .collect();
        let mut features = vec![0.0f32; frames * dim];
        for (c, chunk) in chunks.iter().enumerate() {
            let width = chunk.len() / frames.max(1);
            let offset = c * POINTS_PER_TASK * 3;
            for t in 0..frames {
                features[t * dim + offset..t * dim + offset + width]
                    .copy_from_slice(&chunk[t * width..(t + 1) * width]);
            }
        }
        let centroids = rotations
            .iter()
            .zip(poses)
            .map(|(r, (_, t))| *r * self.rest_centroid + *t)
            .collect();
        Ok(BpsFeatures {
            feature_dim: dim,
            centroids,
            features,
        })
    }

    /// Deltas of some basis points over all frames (they depend only on the
    /// rotation). Returns `[frames, points.len() * 3]`.
    fn encode_points(&self, points: &[Vec3], rotations: &[Mat3]) -> Vec<f32> {
        let mut out = Vec::with_capacity(rotations.len() * points.len() * 3);
        let mut hints: Vec<Option<(u32, Vec3)>> = vec![None; points.len()];
        for rotation in rotations {
            let inverse = rotation.transpose();
            for (b, hint) in points.iter().zip(hints.iter_mut()) {
                let nearest = self.tree.nearest(inverse * *b, *hint);
                // The tree returns indices into `centred_vertices`, the slice
                // it was built from.
                let v = self.centred_vertices[nearest.index as usize];
                *hint = Some((nearest.index, v));
                out.extend_from_slice(&(*rotation * v - *b).to_array());
            }
        }
        out
    }
}

/// Encodes `rest_vertices` moved by each pose: see the module docs.
pub fn encode_frames(
    basis: &BpsBasis,
    rest_vertices: &[Vec3],
    poses: &[(Quat, Vec3)],
) -> Result<BpsFeatures, BpsError> {
    BpsEncoder::new(basis, rest_vertices)?.encode(poses)
}

/// The same features by exhaustive search in the world frame, frame by frame,
/// as the reference computes them (move the mesh, average it, compare every
/// basis point with every vertex; the first of equally near vertices wins).
/// Slow, `O(T · points · vertices)`: for tests and benchmarks.
pub fn encode_frames_brute_force(
    basis: &BpsBasis,
    rest_vertices: &[Vec3],
    poses: &[(Quat, Vec3)],
) -> Result<BpsFeatures, BpsError> {
    if basis.is_empty() {
        return Err(BpsError::EmptyBasis);
    }
    checked_mean(rest_vertices)?;
    let rotations = validated_rotations(poses)?;
    let dim = basis.feature_dim();
    let mut features = vec![0.0f32; poses.len() * dim];
    let centroids: Vec<Vec3> = features
        .par_chunks_mut(dim)
        .zip(rotations.par_iter().zip(poses.par_iter()))
        .map(|(out, (rotation, (_, translation)))| {
            let moved: Vec<Vec3> = rest_vertices
                .iter()
                .map(|v| *rotation * *v + *translation)
                .collect();
            let sum: DVec3 = moved.iter().map(|v| v.as_dvec3()).sum();
            let centroid = (sum / moved.len() as f64).as_vec3();
            for (b, delta) in basis.points.iter().zip(out.chunks_exact_mut(3)) {
                let shifted = *b + centroid;
                let mut best = (f32::INFINITY, Vec3::ZERO);
                for x in &moved {
                    let d2 = x.distance_squared(shifted);
                    if d2 < best.0 {
                        best = (d2, *x);
                    }
                }
                delta.copy_from_slice(&(best.1 - shifted).to_array());
            }
            centroid
        })
        .collect();
    Ok(BpsFeatures {
        feature_dim: dim,
        centroids,
        features,
    })
}

/// Mean of the vertices (f64 accumulation), after checking they are usable.
fn checked_mean(vertices: &[Vec3]) -> Result<Vec3, BpsError> {
    if vertices.is_empty() {
        return Err(BpsError::EmptyMesh);
    }
    if vertices.len() > u32::MAX as usize {
        return Err(BpsError::TooManyVertices {
            count: vertices.len(),
            max: u32::MAX as usize,
        });
    }
    if let Some((index, v)) = vertices.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(BpsError::NonFiniteVertex {
            index,
            vertex: v.to_array(),
        });
    }
    let sum: DVec3 = vertices.iter().map(|v| v.as_dvec3()).sum();
    Ok((sum / vertices.len() as f64).as_vec3())
}

/// Rotation matrices of the (normalised) pose quaternions.
fn validated_rotations(poses: &[(Quat, Vec3)]) -> Result<Vec<Mat3>, BpsError> {
    poses
        .iter()
        .enumerate()
        .map(|(frame, (q, t))| {
            let len = q.length();
            if !q.is_finite() || !t.is_finite() || len < 1e-6 {
                return Err(BpsError::InvalidPose {
                    frame,
                    rotation: q.to_array(),
                    translation: t.to_array(),
                });
            }
            Ok(Mat3::from_quat(*q / len))
        })
        .collect()
}
