//! The two-stage synthesis pipeline: an object track and its mesh in,
//! human motions out. This is the API the server and the command line call.
//!
//! Per window of the chosen track segment ([`crate::windows::WindowPlan`];
//! windows run in order, the samples of a request run together as one batch):
//!
//! 1. canonical frame from the object ([`CanonFrame::from_object_placed`]);
//! 2. BPS of the moving mesh in that frame ([`crate::bps`]) → stage-1
//!    condition `[centroid ‖ deltas]`;
//! 3. stage 1 samples the two palms (normalised), the overlap with the
//!    previous window imposed by replacement conditioning;
//! 4. denormalise, contact constraints ([`crate::contact`]), renormalise;
//! 5. stage 2 samples the body, conditioned on the palms in dims 66..72 and
//!    fixed Gaussian noise elsewhere (the reference's `x_pose_cond`), overlap
//!    imposed likewise;
//! 6. denormalise positions, 6D → rotations, back to the world.
//!
//! Then the windows are cross-faded ([`crate::windows::stitch`]) and turned
//! into [`HumanMotion`]s: the predicted joint positions are kept, local
//! rotations come from the predicted global ones (SMPL rest frame →
//! our rest frame, [`motion_format::rotation::SMPL_TO_INTERNAL`]), and the
//! skeleton's offsets are measured from the prediction.
//!
//! Not reproduced: the reference's tail-freeze heuristic after stage 2
//! (`run_two_stage_pipeline`), which papers over root jumps at the end of
//! padded windows; here short captures are padded and masked like the
//! reference, and longer ones never need padding.

use std::sync::atomic::{AtomicBool, Ordering};

use burn::prelude::*;
use capture_format::{ObjectMesh, ObjectTrack, SYNTHESIS_FPS};
use glam::{Quat, Vec3};
use motion_format::{HandContact, HumanMotion, JOINT_COUNT, ROTATED_JOINT_COUNT};
use serde::{Deserialize, Serialize};

use crate::bps::{BpsEncoder, BpsError};
use crate::bundle::ModelBundle;
use crate::canon::CanonFrame;
use crate::contact::{ContactError, ContactMode, ContactSolver};
use crate::normalize::{HAND_DIM, HAND_DIMS, JOINT_POSITION_DIM};
use crate::sampler::{
    DdimSampler, DdpmSampler, Inpaint, RowNoise, SampleSpec, Sampler, SamplerError, SamplerKind,
};
use crate::windows::{
    BODY_DIM, KnownPrefix, WindowError, WindowPlan, body_rows, hand_rows, stitch, stitch_positions,
    stitch_rotations,
};

mod decode;
mod feet;
mod seams;
mod smooth;

/// What a synthesis request asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthesisOptions {
    /// Sampler of both stages.
    pub sampler: SamplerKind,
    /// Motions to generate (one batch).
    pub samples: usize,
    /// Seed of all noise; a sample depends only on the seed and its index.
    pub seed: u64,
    /// Contact post-processing of the stage-1 palms.
    pub contact_mode: ContactMode,
    /// Which [`ObjectTrack`] segment; `None` = the longest.
    pub segment: Option<usize>,
    /// Stage-1 palm trajectories drawn per sample and window, combined by
    /// `stage1_pick`. 1 = plain sampling.
    pub stage1_candidates: usize,
    /// How several stage-1 candidates become one palm trajectory.
    pub stage1_pick: Stage1Pick,
}

/// How [`SynthesisOptions::stage1_candidates`] palm trajectories become the
/// one that stage 2 is conditioned on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage1Pick {
    /// The candidate whose palms are nearest the object while it moves
    /// ([`crate::contact::ContactResult::hold_cost`]).
    #[default]
    HoldCost,
    /// Their frame-by-frame mean: a Monte-Carlo estimate of the posterior
    /// mean of the palms, which has a lower expected error than any single
    /// draw and is smoother, so the body stage glides less (see the model
    /// card). The sample-to-sample variety of the motion then comes from
    /// stage 2.
    Mean,
}

impl Stage1Pick {
    /// `"hold_cost"` or `"mean"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::HoldCost => "hold_cost",
            Self::Mean => "mean",
        }
    }

    /// Parses [`Self::name`] (also accepts `hold-cost`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "hold_cost" | "hold-cost" => Some(Self::HoldCost),
            "mean" => Some(Self::Mean),
            _ => None,
        }
    }
}

impl Default for SynthesisOptions {
    fn default() -> Self {
        Self {
            sampler: SamplerKind::Ddim { steps: 50 },
            samples: 1,
            seed: 0,
            contact_mode: ContactMode::default(),
            segment: None,
            stage1_candidates: 1,
            stage1_pick: Stage1Pick::HoldCost,
        }
    }
}

/// Pipeline stage of a [`Progress`] report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// BPS encoding of the window's object frames.
    Bps,
    /// Stage-1 sampling (palms).
    Stage1,
    /// Contact constraints.
    Contact,
    /// Stage-2 sampling (full body).
    Stage2,
    /// Stitching windows into motions.
    Stitch,
}

/// A progress report; `step` of `steps` within `stage` of window `window`
/// (0-based) of `windows`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// Current stage.
    pub stage: Stage,
    /// Current window.
    pub window: usize,
    /// Windows in the plan.
    pub windows: usize,
    /// Steps done in this stage.
    pub step: usize,
    /// Steps of this stage.
    pub steps: usize,
}

/// Errors of [`synthesize`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PipelineError {
    /// The cancellation flag was set.
    #[error("synthesis canceled")]
    Canceled,
    /// The requested segment does not exist, or the track has none.
    #[error("segment {index} requested, the track has {count}")]
    NoSegment {
        /// Requested index (`usize::MAX` for "the longest" on an empty track).
        index: usize,
        /// Segments in the track.
        count: usize,
    },
    /// The track is not at the synthesis rate.
    #[error("track is at {fps} fps, synthesis needs {SYNTHESIS_FPS}")]
    FrameRate {
        /// The track's rate.
        fps: f64,
    },
    /// The options are unusable.
    #[error("invalid options: {reason}")]
    Options {
        /// What is wrong.
        reason: String,
    },
    /// The segment cannot be cut into windows (too short).
    #[error(transparent)]
    Window(#[from] WindowError),
    /// The mesh or a pose cannot be BPS-encoded.
    #[error(transparent)]
    Bps(#[from] BpsError),
    /// Contact constraints failed.
    #[error(transparent)]
    Contact(#[from] ContactError),
    /// A sampler failed (not cancellation).
    #[error(transparent)]
    Sampler(SamplerError),
    /// The bundle's models do not fit the pipeline (wrong widths).
    #[error("bundle does not fit the pipeline: {reason}")]
    Bundle {
        /// What is wrong.
        reason: String,
    },
    /// The result is not a valid motion (non-finite values).
    #[error(transparent)]
    Motion(#[from] motion_format::MotionError),
}

impl From<SamplerError> for PipelineError {
    fn from(err: SamplerError) -> Self {
        match err {
            SamplerError::Canceled { .. } => Self::Canceled,
            other => Self::Sampler(other),
        }
    }
}

/// One window's result for every sample, in the world frame.
struct WindowResult {
    /// Contact-corrected palms `[sample][frame]`.
    left: Vec<Vec<Vec3>>,
    right: Vec<Vec<Vec3>>,
    contacts: Vec<Vec<HandContact>>,
    /// Joint positions `[sample][frame]`.
    joints: Vec<Vec<[Vec3; JOINT_COUNT]>>,
    /// Global rotations in the SMPL rest convention `[sample][frame]`.
    rotations: Vec<Vec<[Quat; ROTATED_JOINT_COUNT]>>,
}

/// Synthesises `options.samples` human motions for the object motion of one
/// track segment.
///
/// `progress` sees every sampler step; `cancel` is checked before every
/// network call and between stages, and ends the run with
/// [`PipelineError::Canceled`].
pub fn synthesize(
    bundle: &ModelBundle,
    device: &Device,
    track: &ObjectTrack,
    mesh: &ObjectMesh,
    options: &SynthesisOptions,
    progress: &mut dyn FnMut(Progress),
    cancel: &AtomicBool,
) -> Result<Vec<HumanMotion>, PipelineError> {
    run(bundle, device, track, mesh, options, None, progress, cancel)
}

/// [`synthesize`] with stage 1 replaced by given world-frame palm positions
/// (`[left, right]` for every frame of the selected segment): the paper's
/// OMOMO-GT ablation, and a way to animate a body to hand paths made
/// elsewhere. Contact post-processing still applies per
/// `options.contact_mode`.
#[allow(clippy::too_many_arguments)]
pub fn synthesize_with_palms(
    bundle: &ModelBundle,
    device: &Device,
    track: &ObjectTrack,
    mesh: &ObjectMesh,
    options: &SynthesisOptions,
    palms: &[[Vec3; 2]],
    progress: &mut dyn FnMut(Progress),
    cancel: &AtomicBool,
) -> Result<Vec<HumanMotion>, PipelineError> {
    run(
        bundle,
        device,
        track,
        mesh,
        options,
        Some(palms),
        progress,
        cancel,
    )
}

#[allow(clippy::too_many_arguments)]
fn run(
    bundle: &ModelBundle,
    device: &Device,
    track: &ObjectTrack,
    mesh: &ObjectMesh,
    options: &SynthesisOptions,
    palms: Option<&[[Vec3; 2]]>,
    progress: &mut dyn FnMut(Progress),
    cancel: &AtomicBool,
) -> Result<Vec<HumanMotion>, PipelineError> {
    check_bundle(bundle)?;
    if options.samples == 0 {
        return Err(PipelineError::Options {
            reason: "samples must be at least 1".to_string(),
        });
    }
    if (track.fps - SYNTHESIS_FPS).abs() > 1e-6 {
        return Err(PipelineError::FrameRate { fps: track.fps });
    }
    let segment = match options.segment {
        Some(index) => track.segments.get(index).ok_or(PipelineError::NoSegment {
            index,
            count: track.segments.len(),
        })?,
        None => track.longest_segment().ok_or(PipelineError::NoSegment {
            index: usize::MAX,
            count: 0,
        })?,
    };
    let poses: Vec<(Quat, Vec3)> = segment
        .poses
        .iter()
        .map(|p| (p.rotation.as_quat().normalize(), p.translation.as_vec3()))
        .collect();
    if let Some(palms) = palms
        && palms.len() != poses.len()
    {
        return Err(PipelineError::Options {
            reason: format!(
                "{} palm frames given for a segment of {} frames",
                palms.len(),
                poses.len()
            ),
        });
    }
    let plan = WindowPlan::new(poses.len(), bundle.window_frames, bundle.overlap_frames)?;
    let encoder = BpsEncoder::new(&bundle.basis, &mesh.vertices)?;
    let solver = ContactSolver::new(&mesh.vertices)?;
    let ctx = Context {
        bundle,
        device,
        options,
        plan: &plan,
        encoder: &encoder,
        solver: &solver,
        palms,
        cancel,
    };
    let mut results: Vec<WindowResult> = Vec::with_capacity(plan.windows.len());
    for k in 0..plan.windows.len() {
        let result = ctx.window(k, &poses, &results, progress)?;
        results.push(result);
    }
    check_cancel(cancel)?;
    let windows = plan.windows.len();
    progress(Progress {
        stage: Stage::Stitch,
        window: windows - 1,
        windows,
        step: 0,
        steps: 1,
    });
    let motions = (0..options.samples)
        .map(|s| decode::motion(&ctx, &poses, mesh, &results, s))
        .collect::<Result<Vec<_>, _>>()?;
    progress(Progress {
        stage: Stage::Stitch,
        window: windows - 1,
        windows,
        step: 1,
        steps: 1,
    });
    Ok(motions)
}

/// What every window of one request shares.
struct Context<'a> {
    bundle: &'a ModelBundle,
    device: &'a Device,
    options: &'a SynthesisOptions,
    plan: &'a WindowPlan,
    encoder: &'a BpsEncoder,
    solver: &'a ContactSolver,
    /// Given palms (world) instead of stage 1.
    palms: Option<&'a [[Vec3; 2]]>,
    cancel: &'a AtomicBool,
}

impl Context<'_> {
    /// Runs both stages on window `k`; `done` holds windows `0..k`.
    fn window(
        &self,
        k: usize,
        poses: &[(Quat, Vec3)],
        done: &[WindowResult],
        progress: &mut dyn FnMut(Progress),
    ) -> Result<WindowResult, PipelineError> {
        check_cancel(self.cancel)?;
        let bundle = self.bundle;
        let (samples, model_frames) = (self.options.samples, self.plan.window_len);
        let range = self.plan.windows[k].clone();
        let frames = range.len();
        let windows = self.plan.windows.len();
        let report = |stage, step, steps| Progress {
            stage,
            window: k,
            windows,
            step,
            steps,
        };

        // Canonical frame and BPS.
        progress(report(Stage::Bps, 0, 1));
        let frame = CanonFrame::for_window(
            bundle.canonical_heading,
            &poses[range.clone()],
            self.encoder.rest_centroid(),
            bundle.object_placement,
        )
        .ok_or_else(|| PipelineError::Options {
            reason: format!("window {k} has no frames"),
        })?;
        let to_canonical = frame.to_canonical();
        let canonical: Vec<(Quat, Vec3)> = poses[range.clone()]
            .iter()
            .map(|p| to_canonical.pose(*p))
            .collect();
        let frame_mask = (frames < model_frames).then(|| {
            let row: Vec<f32> = (0..model_frames)
                .map(|t| if t < frames { 1.0 } else { 0.0 })
                .collect();
            repeat_rows(&row, samples, [1, model_frames], self.device)
                .reshape([samples, model_frames])
        });

        // Stage 1: palms.
        let known = self.plan.known_range(k);
        let inpaint1 = if known.is_empty() || self.palms.is_some() {
            None
        } else {
            let prefix = self.prefix_plan(k);
            let mut rows = Vec::with_capacity(samples);
            for s in 0..samples {
                let left = stitch_positions(&prefix, &per_window(done, |w| wrap(&w.left[s])))?;
                let right = stitch_positions(&prefix, &per_window(done, |w| wrap(&w.right[s])))?;
                let (l, r) = (unwrap(&left[known.clone()]), unwrap(&right[known.clone()]));
                rows.push(hand_rows(&l, &r, &frame, &bundle.stats)?);
            }
            Some(self.inpaint(&rows, HAND_DIM)?)
        };
        let hands = match self.palms {
            // Given palms: the same normalised rows stage 1 would produce.
            Some(palms) => {
                let mut row = vec![0f32; model_frames * HAND_DIM];
                for t in 0..frames {
                    let [l, r] = palms[range.start + t];
                    let canonical = bundle
                        .stats
                        .normalize_hands(to_canonical.point(l), to_canonical.point(r));
                    row[t * HAND_DIM..(t + 1) * HAND_DIM].copy_from_slice(&canonical);
                }
                progress(report(Stage::Bps, 1, 1));
                progress(report(Stage::Stage1, 1, 1));
                row.repeat(samples) // [S, W, 6]
            }
            None => {
                // Candidates: rows s·K + c, candidate 0 with the seeds of
                // plain sampling.
                let candidates = self.options.stage1_candidates.max(1);
                let rows = samples * candidates;
                // Every row sees the same object: encode the BPS once.
                let cond1 = self.stage1_condition(&canonical)?; // [1, W, 3075]
                progress(report(Stage::Bps, 1, 1));
                let encoded1 = bundle.stage1.encode_condition(cond1).repeat_dim(0, rows); // [S·K, W, 259]
                let inpaint1 = match (inpaint1, candidates) {
                    (Some(i), c) if c > 1 => Some(Inpaint {
                        known: repeat_each(i.known, c),
                        mask: repeat_each(i.mask, c),
                    }),
                    (i, _) => i,
                };
                let mask1 = frame_mask
                    .as_ref()
                    .map(|m| m.clone().slice([0..1, 0..model_frames]).repeat_dim(0, rows));
                let seeds1: Vec<u32> = (0..samples)
                    .flat_map(|s| {
                        (0..candidates).map(move |c| {
                            derive_seed(
                                self.options.seed,
                                s,
                                k,
                                NoisePurpose::Stage1 as u64 + 16 * c as u64,
                            )
                        })
                    })
                    .collect();
                let hands = self.sample(
                    Stage::Stage1,
                    encoded1,
                    mask1,
                    inpaint1.as_ref(),
                    [rows, model_frames, HAND_DIM],
                    seeds1,
                    &mut |step, steps| progress(report(Stage::Stage1, step, steps)),
                )?;
                let hands = to_vec(hands)?; // [S·K, W, 6]
                match (candidates, self.options.stage1_pick) {
                    (1, _) => hands,
                    // Min–max normalisation is affine per channel, so the
                    // mean of normalised rows is the normalised mean.
                    (_, Stage1Pick::Mean) => mean_candidates(&hands, candidates, samples),
                    (_, Stage1Pick::HoldCost) => {
                        self.pick_candidates(&hands, candidates, &canonical)?
                    }
                }
            }
        };

        // Contacts, in the canonical frame, real frames only.
        progress(report(Stage::Contact, 0, 1));
        let to_world = frame.to_world();
        let mut result = WindowResult {
            left: Vec::new(),
            right: Vec::new(),
            contacts: Vec::new(),
            joints: Vec::new(),
            rotations: Vec::new(),
        };
        let mut cond2 = vec![0f32; samples * model_frames * BODY_DIM];
        let cond_noise = RowNoise::new(&self.seeds(k, NoisePurpose::Stage2Condition))
            .draw_all(model_frames, BODY_DIM);
        for s in 0..samples {
            let row_len = model_frames * HAND_DIM;
            let (left, right) = palm_tracks(
                &hands[s * row_len..(s + 1) * row_len],
                frames,
                &bundle.stats,
            )?;
            let solved =
                self.solver
                    .solve(&self.options.contact_mode, &canonical, &left, &right)?;
            // Stage-2 condition: palms in 66..72, noise elsewhere (x_pose_cond).
            for t in 0..model_frames {
                let at = (s * model_frames + t) * BODY_DIM;
                cond2[at..at + BODY_DIM].copy_from_slice(&cond_noise[at..at + BODY_DIM]);
                let palms = if t < frames {
                    bundle
                        .stats
                        .normalize_hands(solved.left[t], solved.right[t])
                } else {
                    [0.0; HAND_DIM]
                };
                cond2[at + HAND_DIMS.start..at + HAND_DIMS.end].copy_from_slice(&palms);
            }
            result
                .left
                .push(solved.left.iter().map(|p| to_world.point(*p)).collect());
            result
                .right
                .push(solved.right.iter().map(|p| to_world.point(*p)).collect());
            result.contacts.push(solved.contacts);
        }
        progress(report(Stage::Contact, 1, 1));

        // Stage 2: body.
        let inpaint2 = if known.is_empty() {
            None
        } else {
            let prefix = self.prefix_plan(k);
            let mut rows = Vec::with_capacity(samples);
            for s in 0..samples {
                let joints = stitch_positions(&prefix, &per_window(done, |w| w.joints[s].clone()))?;
                let rotations =
                    stitch_rotations(&prefix, &per_window(done, |w| w.rotations[s].clone()))?;
                rows.push(body_rows(
                    &joints[known.clone()],
                    &rotations[known.clone()],
                    &frame,
                    &bundle.stats,
                )?);
            }
            Some(self.inpaint(&rows, BODY_DIM)?)
        };
        let cond2 = Tensor::from_data(
            TensorData::new(cond2, [samples, model_frames, BODY_DIM]),
            self.device,
        );
        let body = self.sample(
            Stage::Stage2,
            cond2,
            frame_mask,
            inpaint2.as_ref(),
            [samples, model_frames, BODY_DIM],
            self.seeds(k, NoisePurpose::Stage2),
            &mut |step, steps| progress(report(Stage::Stage2, step, steps)),
        )?;
        let body = to_vec(body)?; // [S, W, 204]
        for s in 0..samples {
            let (joints, rotations) = decode::body_frames(
                &body[s * model_frames * BODY_DIM..],
                frames,
                &bundle.stats,
                &frame,
            );
            result.joints.push(joints);
            result.rotations.push(rotations);
        }
        // The first free frame continues from the fixed overlap.
        if !known.is_empty() {
            let seam = known.end - range.start;
            for s in 0..samples {
                seams::ease_points(&mut result.joints[s], seam);
                seams::ease_rotations(&mut result.rotations[s], seam);
                seams::ease_point_track(&mut result.left[s], seam);
                seams::ease_point_track(&mut result.right[s], seam);
            }
        }
        Ok(result)
    }

    /// Of each sample's `candidates` stage-1 rows (`[S·K, W, 6]`), the one
    /// with the lowest hold cost under the request's contact mode; `[S, W, 6]`.
    fn pick_candidates(
        &self,
        hands: &[f32],
        candidates: usize,
        canonical: &[(Quat, Vec3)],
    ) -> Result<Vec<f32>, PipelineError> {
        let (samples, model_frames) = (self.options.samples, self.plan.window_len);
        let frames = canonical.len();
        let row_len = model_frames * HAND_DIM;
        let mut out = Vec::with_capacity(samples * row_len);
        for s in 0..samples {
            let mut best = (f32::INFINITY, 0);
            for c in 0..candidates {
                let row = &hands[(s * candidates + c) * row_len..][..row_len];
                let (left, right) = palm_tracks(row, frames, &self.bundle.stats)?;
                let cost = self
                    .solver
                    .solve(&self.options.contact_mode, canonical, &left, &right)?
                    .hold_cost();
                if cost < best.0 {
                    best = (cost, c);
                }
            }
            out.extend_from_slice(&hands[(s * candidates + best.1) * row_len..][..row_len]);
        }
        Ok(out)
    }

    /// The raw stage-1 condition of one window, zero-padded, as one row:
    /// BPS centroid (3) and features (3072) per frame.
    fn stage1_condition(&self, canonical: &[(Quat, Vec3)]) -> Result<Tensor<3>, PipelineError> {
        let model_frames = self.plan.window_len;
        let bps = self.encoder.encode(canonical)?;
        let d_cond = self.bundle.stage1_config.d_cond_raw();
        let mut cond = vec![0f32; model_frames * d_cond]; // [W, 3 + 3072], zero padding
        for t in 0..canonical.len() {
            let row = &mut cond[t * d_cond..(t + 1) * d_cond];
            row[..3].copy_from_slice(&bps.centroids[t].to_array());
            row[3..].copy_from_slice(&bps.features[t * bps.feature_dim..(t + 1) * bps.feature_dim]);
        }
        Ok(Tensor::from_data(
            TensorData::new(cond, [1, model_frames, d_cond]),
            self.device,
        ))
    }

    /// The plan of windows `0..k`, to stitch what is done so far.
    fn prefix_plan(&self, k: usize) -> WindowPlan {
        WindowPlan {
            windows: self.plan.windows[..k].to_vec(),
            window_len: self.plan.window_len,
            overlap: self.plan.overlap,
            total_frames: self.plan.windows[k - 1].end,
        }
    }

    /// Known leading rows of every sample → replacement conditioning.
    fn inpaint(&self, rows: &[Vec<f32>], dim: usize) -> Result<Inpaint, PipelineError> {
        let frames = self.plan.window_len;
        let (mut known, mut mask) = (Vec::new(), Vec::new());
        for r in rows {
            let prefix = KnownPrefix::from_rows(r, dim, frames)?;
            known.extend(prefix.values);
            mask.extend(prefix.mask);
        }
        let shape = [rows.len(), frames, dim];
        Ok(Inpaint {
            known: Tensor::from_data(TensorData::new(known, shape), self.device),
            mask: Tensor::from_data(TensorData::new(mask, shape), self.device),
        })
    }

    /// One sampling run of `model` on an encoded condition.
    #[allow(clippy::too_many_arguments)]
    fn sample(
        &self,
        stage: Stage,
        cond: Tensor<3>,
        frame_mask: Option<Tensor<2>>,
        inpaint: Option<&Inpaint>,
        shape: [usize; 3],
        seeds: Vec<u32>,
        on_step: &mut dyn FnMut(usize, usize),
    ) -> Result<Tensor<3>, PipelineError> {
        let spec = SampleSpec {
            schedule: &self.bundle.schedule,
            device: self.device,
            shape,
            inpaint,
            cancel: self.cancel,
        };
        let b = shape[0];
        let device = self.device;
        let (model, packed) = match stage {
            Stage::Stage1 => (&self.bundle.stage1, self.bundle.packed().map(|p| &p[0])),
            _ => (&self.bundle.stage2, self.bundle.packed().map(|p| &p[1])),
        };
        // The packed forward wants plain buffers: convert the condition and
        // the mask once per run, not once per step.
        let packed = match packed {
            Some(p) => {
                let mask = match &frame_mask {
                    Some(m) => Some(to_vec(m.clone().unsqueeze_dim::<3>(2))?),
                    None => None,
                };
                Some((p, to_vec(cond.clone())?, mask))
            }
            None => None,
        };
        let mut denoise = |x_t: Tensor<3>, t: usize| {
            let steps =
                Tensor::<1, Int>::from_data(TensorData::new(vec![t as i64; b], [b]), device);
            match &packed {
                Some((p, cond, mask)) => p.forward(x_t, cond, steps, mask.as_deref()),
                None => model.forward_encoded(x_t, cond.clone(), steps, frame_mask.clone()),
            }
        };
        let mut noise = RowNoise::new(&seeds);
        let out = match self.options.sampler {
            SamplerKind::Ddpm => DdpmSampler.sample(spec, &mut denoise, &mut noise, on_step),
            SamplerKind::Ddim { steps } => DdimSampler {
                steps,
                eta: self.bundle.sampler.ddim_eta,
            }
            .sample(spec, &mut denoise, &mut noise, on_step),
        }?;
        Ok(out)
    }

    /// One noise seed per sample for window `k` and `purpose`.
    fn seeds(&self, k: usize, purpose: NoisePurpose) -> Vec<u32> {
        (0..self.options.samples)
            .map(|s| derive_seed(self.options.seed, s, k, purpose as u64))
            .collect()
    }
}

/// The independent noise streams of one window.
#[derive(Debug, Clone, Copy)]
enum NoisePurpose {
    Stage1 = 1,
    Stage2 = 2,
    Stage2Condition = 3,
}

/// A 32-bit stream seed from the request seed, sample, window and purpose
/// (SplitMix64 finaliser over the combined key).
fn derive_seed(seed: u64, sample: usize, window: usize, purpose: u64) -> u32 {
    let mut z = seed;
    for part in [sample as u64, window as u64, purpose] {
        z = z
            .wrapping_add(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(part.wrapping_mul(0xD6E8_FEB8_6659_FD93));
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
    }
    // Keep the high half: the low bits of a multiply-mix are the weaker ones.
    (z >> 32) as u32
}

impl RowNoise {
    /// All rows' `[t, d]` draws at once, row-major `[rows, t, d]`.
    fn draw_all(mut self, t: usize, d: usize) -> Vec<f32> {
        crate::sampler::NoiseSource::draw(&mut self, t, d)
    }
}

fn check_cancel(cancel: &AtomicBool) -> Result<(), PipelineError> {
    if cancel.load(Ordering::Relaxed) {
        Err(PipelineError::Canceled)
    } else {
        Ok(())
    }
}

/// The bundle's networks must have the pipeline's widths.
fn check_bundle(bundle: &ModelBundle) -> Result<(), PipelineError> {
    let bad = |reason: String| Err(PipelineError::Bundle { reason });
    let expected_bps = crate::denoiser::CENTROID_DIM + bundle.basis.feature_dim();
    if bundle.stage1_config.d_feats != HAND_DIM || bundle.stage1_config.d_cond_raw() != expected_bps
    {
        return bad(format!(
            "stage 1 must map {HAND_DIM} palms with a {expected_bps}-wide condition, config has {} and {}",
            bundle.stage1_config.d_feats,
            bundle.stage1_config.d_cond_raw()
        ));
    }
    if bundle.stage2_config.d_feats != BODY_DIM || bundle.stage2_config.bps.is_some() {
        return bad(format!(
            "stage 2 must map the {BODY_DIM}-wide body conditioned on itself, config has {}",
            bundle.stage2_config.d_feats
        ));
    }
    const { assert!(JOINT_POSITION_DIM + ROTATED_JOINT_COUNT * 6 == BODY_DIM) };
    Ok(())
}

/// `rows` (one sample's `[t, d]`) repeated for every sample: `[samples, t, d]`.
fn repeat_rows(rows: &[f32], samples: usize, [t, d]: [usize; 2], device: &Device) -> Tensor<3> {
    let mut values = Vec::with_capacity(samples * rows.len());
    for _ in 0..samples {
        values.extend_from_slice(rows);
    }
    Tensor::from_data(TensorData::new(values, [samples, t, d]), device)
}

fn to_vec(tensor: Tensor<3>) -> Result<Vec<f32>, PipelineError> {
    tensor
        .into_data()
        .try_into_vec::<f32>()
        .map_err(|err| PipelineError::Bundle {
            reason: format!("model output is not f32: {err:?}"),
        })
}

/// The first `frames` frames of one stage-1 row (`[W, 6]`, normalised) as
/// left and right palm positions in the canonical frame.
fn palm_tracks(
    row: &[f32],
    frames: usize,
    stats: &crate::normalize::JointStats,
) -> Result<(Vec<Vec3>, Vec<Vec3>), PipelineError> {
    row.chunks_exact(HAND_DIM)
        .take(frames)
        .map(|palms| {
            let palms: &[f32; HAND_DIM] = palms.try_into().map_err(|_| PipelineError::Bundle {
                reason: "stage-1 output has the wrong width".to_string(),
            })?;
            Ok(stats.denormalize_hands(palms))
        })
        .collect::<Result<Vec<(Vec3, Vec3)>, PipelineError>>()
        .map(|pairs| pairs.into_iter().unzip())
}

/// `[B, T, D]` → `[B·c, T, D]`, each row repeated `c` times in place.
fn repeat_each(rows: Tensor<3>, c: usize) -> Tensor<3> {
    let [b, t, d] = rows.dims();
    rows.reshape([b, 1, t, d])
        .repeat_dim(1, c)
        .reshape([b * c, t, d])
}

/// One value per finished window.
fn per_window<T>(done: &[WindowResult], f: impl Fn(&WindowResult) -> T) -> Vec<T> {
    done.iter().map(f).collect()
}

/// Palms as one-joint frames, for the position stitcher.
fn wrap(points: &[Vec3]) -> Vec<[Vec3; 1]> {
    points.iter().map(|p| [*p]).collect()
}

fn unwrap(frames: &[[Vec3; 1]]) -> Vec<Vec3> {
    frames.iter().map(|f| f[0]).collect()
}

/// The mean of each sample's `candidates` consecutive rows: `[S·K, W, C]`
/// → `[S, W, C]`.
fn mean_candidates(rows: &[f32], candidates: usize, samples: usize) -> Vec<f32> {
    let row_len = rows.len() / (samples * candidates).max(1);
    let mut out = vec![0f32; samples * row_len];
    for (s, mean) in out.chunks_exact_mut(row_len.max(1)).enumerate() {
        for c in 0..candidates {
            let row = &rows[(s * candidates + c) * row_len..][..row_len];
            for (m, v) in mean.iter_mut().zip(row) {
                *m += v;
            }
        }
        mean.iter_mut().for_each(|m| *m /= candidates as f32);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::mean_candidates;

    #[test]
    fn candidates_average_per_sample_and_channel() {
        // 2 samples × 2 candidates, rows of 3 values.
        let rows = [
            1.0, 2.0, 3.0, 3.0, 4.0, 5.0, // sample 0
            -1.0, 0.0, 1.0, 1.0, 0.0, -1.0, // sample 1
        ];
        assert_eq!(
            mean_candidates(&rows, 2, 2),
            vec![2.0, 3.0, 4.0, 0.0, 0.0, 0.0]
        );
        assert_eq!(mean_candidates(&rows[..6], 1, 2), rows[..6].to_vec());
    }
}
