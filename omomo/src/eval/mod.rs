//! Evaluation: the paper's metrics ([`metrics`], [`collision`]) over test
//! windows, best-of-N (the sample with the lowest MPJPE, all other metrics
//! from that sample, as the reference) and mean-over-N, as a table and JSON.
//!
//! A row is a [`Method`]: anything that turns an object track window into a
//! person. Built in: the no-learning [`baseline`] and the ground truth
//! itself (a sanity row: errors 0, its own foot sliding and collisions).
//! Model rows (default model, contact constraints off, reference contact
//! mode, ground-truth hands) wrap the synthesis pipeline in a
//! [`FnMethod`].
//!
//! MPVPE is measured on our body mesh ([`motion_format::BodyMesh`], the
//! capsule body the GLB export draws), not on SMPL-X (not shipped): each
//! motion's mesh is built from its own skeleton and skinned by its own pose,
//! so it is not comparable with the paper's SMPL-X figures.

pub mod baseline;
pub mod collision;
pub mod metrics;

use capture_format::ObjectMesh;
use glam::{Quat, Vec3};
use motion_format::{BodyMesh, HumanMotion};
use serde::Serialize;

use crate::data::store::StoredSequence;
use crate::train::samples::window_starts;

use collision::{ClosedMesh, Collision, body_points};
use metrics::{ContactScores, Joints};

/// Contact threshold of the reference (joints24), metres.
pub const CONTACT_M: f32 = 0.05;

/// One evaluation input: an object track window and the true person.
#[derive(Debug, Clone)]
pub struct EvalWindow {
    /// `"<sequence seed>:<start frame>"`.
    pub name: String,
    /// Object mesh, object frame.
    pub mesh: ObjectMesh,
    /// Object-to-world poses.
    pub poses: Vec<(Quat, Vec3)>,
    /// The true person over the same frames.
    pub gt: HumanMotion,
}

/// Cuts test sequences into the reference's windows (120 frames, stride 60).
pub fn eval_windows(seqs: &[StoredSequence]) -> Vec<EvalWindow> {
    let mut out = Vec::new();
    for s in seqs {
        let Some(object) = &s.motion.object else {
            continue;
        };
        for (start, end) in window_starts(s.motion.frame_count()) {
            let m = &s.motion;
            let gt = HumanMotion {
                fps: m.fps,
                skeleton: m.skeleton.clone(),
                joint_positions: m.joint_positions[start..end].to_vec(),
                global_rotations: m.global_rotations[start..end].to_vec(),
                local_rotations: m.local_rotations[start..end].to_vec(),
                root_translation: m.root_translation[start..end].to_vec(),
                contacts: m.contacts[start..end].to_vec(),
                object: None,
                metadata: m.metadata.clone(),
            };
            out.push(EvalWindow {
                name: format!("{}:{start}", s.seed),
                mesh: s.mesh.clone(),
                poses: object.rotations[start..end]
                    .iter()
                    .copied()
                    .zip(object.translations[start..end].iter().copied())
                    .collect(),
                gt,
            });
        }
    }
    out
}

/// Metrics of one sample against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SampleMetrics {
    /// Palm error, mm.
    pub hand_jpe_mm: f32,
    /// Palm error over the frames the truth is in contact, mm.
    pub hand_jpe_contact_mm: f32,
    /// Palm error over the frames the truth is not in contact, mm.
    pub hand_jpe_free_mm: f32,
    /// Root-relative joint error, mm.
    pub mpjpe_mm: f32,
    /// Root position error, mm.
    pub t_root_mm: f32,
    /// Root orientation error (Frobenius).
    pub o_root: f32,
    /// Foot sliding of the sample (floor estimated on it).
    pub foot_sliding: f32,
    /// Hand–object contact agreement at 5 cm.
    pub contact: ContactScores,
    /// Agreement of the motion's own contact channel (either hand held)
    /// with the truth: where it beats `contact`, the body does not carry
    /// out the contacts it states.
    pub stated_contact: ContactScores,
    /// The body's contacts at 5 cm against its own contact channel.
    pub contact_execution: ContactExecution,
    /// Penetration of the body proxy into the object.
    pub collision: Collision,
    /// Mean vertex error of the body mesh, mm (see the module doc): `None`
    /// where the two meshes do not correspond (a degenerate skeleton).
    pub mpvpe_mm: Option<f32>,
}

fn moved_vertices(w: &EvalWindow) -> Vec<Vec<Vec3>> {
    w.poses
        .iter()
        .map(|(q, t)| w.mesh.vertices.iter().map(|v| *q * *v + *t).collect())
        .collect()
}

/// The first `n` frames of `motion`'s body mesh as the GLB export poses it
/// (from its root translation and global rotations).
fn body_vertices(motion: &HumanMotion, n: usize) -> Vec<Vec<Vec3>> {
    let mesh = BodyMesh::new(&motion.skeleton);
    motion.root_translation[..n]
        .iter()
        .zip(&motion.global_rotations[..n])
        .map(|(root, global)| {
            mesh.posed(
                &motion.skeleton.positions_from_global(*root, global),
                global,
            )
        })
        .collect()
}

/// Scores `pred` on `window`.
pub fn sample_metrics(
    pred: &HumanMotion,
    window: &EvalWindow,
    gt_contacts: &[bool],
    mesh: &ClosedMesh,
    verts: &[Vec<Vec3>],
) -> SampleMetrics {
    let n = pred.frame_count().min(window.gt.frame_count());
    let (p, g): (&[Joints], &[Joints]) =
        (&pred.joint_positions[..n], &window.gt.joint_positions[..n]);
    let root_p: Vec<Quat> = pred.global_rotations[..n].iter().map(|r| r[0]).collect();
    let root_g: Vec<Quat> = window.gt.global_rotations[..n]
        .iter()
        .map(|r| r[0])
        .collect();
    let pred_contacts = metrics::contact_labels(p, &verts[..n], CONTACT_M);
    let stated: Vec<bool> = (0..n)
        .map(|t| pred.contacts.get(t).is_some_and(|c| c.left || c.right))
        .collect();
    let points: Vec<Vec<Vec3>> = p.iter().map(body_points).collect();
    SampleMetrics {
        hand_jpe_mm: metrics::hand_jpe_mm(p, g),
        hand_jpe_contact_mm: metrics::hand_jpe_where_mm(p, g, &gt_contacts[..n]),
        hand_jpe_free_mm: metrics::hand_jpe_where_mm(
            p,
            g,
            &gt_contacts[..n].iter().map(|c| !c).collect::<Vec<_>>(),
        ),
        mpjpe_mm: metrics::mpjpe_mm(p, g),
        t_root_mm: metrics::root_translation_mm(p, g),
        o_root: metrics::root_orientation(&root_p, &root_g),
        foot_sliding: metrics::foot_sliding(p),
        contact: metrics::contact_scores(&pred_contacts, &gt_contacts[..n]),
        stated_contact: metrics::contact_scores(&stated, &gt_contacts[..n]),
        contact_execution: ContactExecution::of(&stated, &pred_contacts),
        collision: collision::collision(&points, mesh, &window.poses[..n]),
        mpvpe_mm: metrics::mpvpe_mm(
            &body_vertices(pred, n),
            &pred.root_translation[..n],
            &body_vertices(&window.gt, n),
            &window.gt.root_translation[..n],
        ),
    }
}

/// Frame counts of how a body carries out its stated contacts.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ContactExecution {
    /// Frames stated held.
    pub held: usize,
    /// Of those, frames with neither palm within 5 cm.
    pub held_unreached: usize,
    /// Frames stated free.
    pub free: usize,
    /// Of those, frames with a palm within 5 cm.
    pub free_touching: usize,
}

impl ContactExecution {
    fn of(stated: &[bool], touching: &[bool]) -> Self {
        let mut e = Self::default();
        for (&s, &t) in stated.iter().zip(touching) {
            if s {
                e.held += 1;
                e.held_unreached += usize::from(!t);
            } else {
                e.free += 1;
                e.free_touching += usize::from(t);
            }
        }
        e
    }

    /// Percent of held frames unreached and of free frames touching, over
    /// all of `ms`.
    fn pooled(ms: &[SampleMetrics]) -> (f32, f32) {
        let sum = |f: &dyn Fn(&ContactExecution) -> usize| {
            ms.iter().map(|m| f(&m.contact_execution)).sum::<usize>() as f32
        };
        let percent = |a: f32, b: f32| if b > 0.0 { 100.0 * a / b } else { 0.0 };
        (
            percent(sum(&|e| e.held_unreached), sum(&|e| e.held)),
            percent(sum(&|e| e.free_touching), sum(&|e| e.free)),
        )
    }
}

/// A way to produce a person for a window (one row of the table).
pub trait Method {
    /// Row name.
    fn name(&self) -> &str;
    /// Sample number `sample` for `window`.
    fn sample(&mut self, window: &EvalWindow, sample: u32) -> Result<HumanMotion, String>;
    /// Whether samples differ (deterministic methods are run once).
    fn stochastic(&self) -> bool {
        true
    }
}

/// A [`Method`] from a closure (wraps the synthesis pipeline).
pub struct FnMethod<F> {
    /// Row name.
    pub name: String,
    /// The sampler.
    pub f: F,
}

impl<F: FnMut(&EvalWindow, u32) -> Result<HumanMotion, String>> Method for FnMethod<F> {
    fn name(&self) -> &str {
        &self.name
    }
    fn sample(&mut self, window: &EvalWindow, sample: u32) -> Result<HumanMotion, String> {
        (self.f)(window, sample)
    }
}

/// The ground truth as a method (sanity row).
pub struct GroundTruth;

impl Method for GroundTruth {
    fn name(&self) -> &str {
        "ground truth"
    }
    fn sample(&mut self, window: &EvalWindow, _: u32) -> Result<HumanMotion, String> {
        Ok(window.gt.clone())
    }
    fn stochastic(&self) -> bool {
        false
    }
}

/// The procedural baseline as a method.
pub struct Baseline<'a> {
    /// Gait database.
    pub db: &'a crate::data::gait::MotionDatabase,
}

impl Method for Baseline<'_> {
    fn name(&self) -> &str {
        "no-learning baseline"
    }
    fn sample(&mut self, w: &EvalWindow, _: u32) -> Result<HumanMotion, String> {
        baseline::baseline_motion(&w.mesh, &w.poses, &w.gt.skeleton, self.db, w.gt.fps)
            .map_err(|e| e.to_string())
    }
    fn stochastic(&self) -> bool {
        false
    }
}

/// Averages of [`SampleMetrics`] over windows.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Averages {
    /// Hand JPE, mm.
    pub hand_jpe_mm: f32,
    /// Hand JPE over true-contact frames, mm.
    pub hand_jpe_contact_mm: f32,
    /// Hand JPE over frames without true contact, mm.
    pub hand_jpe_free_mm: f32,
    /// MPJPE, mm.
    pub mpjpe_mm: f32,
    /// T_root, mm.
    pub t_root_mm: f32,
    /// O_root.
    pub o_root: f32,
    /// Foot sliding.
    pub foot_sliding: f32,
    /// Contact precision.
    pub contact_precision: f32,
    /// Contact recall.
    pub contact_recall: f32,
    /// Contact F1.
    pub contact_f1: f32,
    /// F1 of the motion's own contact channel (see
    /// [`SampleMetrics::stated_contact`]).
    pub stated_contact_f1: f32,
    /// Frames the motion says a hand holds the object but neither palm is
    /// within 5 cm of it, % of the held frames (pooled over windows).
    pub unreached_hold_percent: f32,
    /// Frames the motion says no hand holds the object but a palm is
    /// within 5 cm of it, % of the free frames (pooled over windows).
    pub touching_free_percent: f32,
    /// Collision, % of frames.
    pub collision_percent: f32,
    /// Collision depth, m.
    pub collision_depth_m: f32,
    /// MPVPE, mm (`None` when any sample has none).
    pub mpvpe_mm: Option<f32>,
}

fn average(ms: &[SampleMetrics]) -> Averages {
    let n = ms.len().max(1) as f32;
    let s = |f: &dyn Fn(&SampleMetrics) -> f32| ms.iter().map(f).sum::<f32>() / n;
    let (unreached_hold_percent, touching_free_percent) = ContactExecution::pooled(ms);
    Averages {
        hand_jpe_mm: s(&|m| m.hand_jpe_mm),
        hand_jpe_contact_mm: s(&|m| m.hand_jpe_contact_mm),
        hand_jpe_free_mm: s(&|m| m.hand_jpe_free_mm),
        mpjpe_mm: s(&|m| m.mpjpe_mm),
        t_root_mm: s(&|m| m.t_root_mm),
        o_root: s(&|m| m.o_root),
        foot_sliding: s(&|m| m.foot_sliding),
        contact_precision: s(&|m| m.contact.precision),
        contact_recall: s(&|m| m.contact.recall),
        contact_f1: s(&|m| m.contact.f1),
        stated_contact_f1: s(&|m| m.stated_contact.f1),
        unreached_hold_percent,
        touching_free_percent,
        collision_percent: s(&|m| m.collision.percent),
        collision_depth_m: s(&|m| m.collision.depth_m),
        mpvpe_mm: ms
            .iter()
            .map(|m| m.mpvpe_mm)
            .sum::<Option<f32>>()
            .map(|sum| sum / n),
    }
}

/// One row of the result table.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Method name.
    pub method: String,
    /// Windows scored.
    pub windows: usize,
    /// Samples per window.
    pub samples: u32,
    /// Best of N (lowest MPJPE per window).
    pub best: Averages,
    /// Mean over the N samples.
    pub mean: Averages,
    /// Windows the method failed on (skipped), with the reason.
    pub failures: Vec<String>,
}

/// Best sample of a window: argmin MPJPE.
pub fn best_of(samples: &[SampleMetrics]) -> Option<SampleMetrics> {
    samples
        .iter()
        .copied()
        .min_by(|a, b| a.mpjpe_mm.total_cmp(&b.mpjpe_mm))
}

/// Scores `method` on every window with `samples` samples each.
pub fn evaluate(method: &mut dyn Method, windows: &[EvalWindow], samples: u32) -> Row {
    let n = if method.stochastic() {
        samples.max(1)
    } else {
        1
    };
    let (mut best, mut all, mut failures) = (Vec::new(), Vec::new(), Vec::new());
    for w in windows {
        let mesh = ClosedMesh::new(w.mesh.vertices.clone(), w.mesh.faces.clone());
        let verts = moved_vertices(w);
        let gt_contacts = metrics::contact_labels(&w.gt.joint_positions, &verts, CONTACT_M);
        let mut per = Vec::new();
        for k in 0..n {
            match method.sample(w, k) {
                Ok(m) => per.push(sample_metrics(&m, w, &gt_contacts, &mesh, &verts)),
                Err(e) => failures.push(format!("{} sample {k}: {e}", w.name)),
            }
        }
        if let Some(b) = best_of(&per) {
            best.push(b);
        }
        all.extend(per);
    }
    Row {
        method: method.name().to_string(),
        windows: best.len(),
        samples: n,
        best: average(&best),
        mean: average(&all),
        failures,
    }
}

/// A markdown table of best-of-N rows (and mean-over-N in brackets).
pub fn table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| method | N | hand JPE mm | MPJPE mm | T_root mm | O_root | FS | C_prec | C_rec | F1 | coll % | depth m | MPVPE |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let (b, m) = (&r.best, &r.mean);
        s += &format!(
            "| {} | {} | {:.1} ({:.1}) | {:.1} ({:.1}) | {:.1} ({:.1}) | {:.3} ({:.3}) | {:.2} ({:.2}) | {:.3} | {:.3} | {:.3} ({:.3}) | {:.1} | {:.3} | {} |\n",
            r.method,
            r.samples,
            b.hand_jpe_mm,
            m.hand_jpe_mm,
            b.mpjpe_mm,
            m.mpjpe_mm,
            b.t_root_mm,
            m.t_root_mm,
            b.o_root,
            m.o_root,
            b.foot_sliding,
            m.foot_sliding,
            b.contact_precision,
            b.contact_recall,
            b.contact_f1,
            m.contact_f1,
            b.collision_percent,
            b.collision_depth_m,
            match (b.mpvpe_mm, m.mpvpe_mm) {
                (Some(b), Some(m)) => format!("{b:.1} ({m:.1})"),
                _ => "n/a".into(),
            },
        );
    }
    s
}

/// Everything `omomo eval` prints and writes.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Dataset folder.
    pub data: String,
    /// Split scored.
    pub split: String,
    /// Number of windows.
    pub windows: usize,
    /// One row per method.
    pub rows: Vec<Row>,
}

impl EvalReport {
    /// The markdown table.
    pub fn table(&self) -> String {
        table(&self.rows)
    }
}

/// `omomo eval`: scores every method on the windows of `split` in the
/// dataset folder `data_dir`, `samples` samples per window for stochastic
/// methods.
pub fn run_eval(
    data_dir: &std::path::Path,
    split: crate::data::Split,
    methods: &mut [&mut dyn Method],
    samples: u32,
    max_windows: Option<usize>,
) -> Result<EvalReport, crate::data::DataError> {
    let seqs = crate::data::store::load_dataset(data_dir, &[split])?;
    let mut windows = eval_windows(&seqs);
    if let Some(m) = max_windows {
        windows.truncate(m);
    }
    let rows = methods
        .iter_mut()
        .map(|m| evaluate(&mut **m, &windows, samples))
        .collect();
    Ok(EvalReport {
        data: data_dir.display().to_string(),
        split: split.name().to_string(),
        windows: windows.len(),
        rows,
    })
}

/// The synthesis pipeline as a method: all N samples of a window come from
/// one batched [`crate::pipeline::synthesize`] call (sample k uses index k
/// of that batch).
pub struct PipelineMethod<'a> {
    /// Row name.
    pub name: String,
    /// The model.
    pub bundle: &'a crate::bundle::ModelBundle,
    /// Device to run on.
    pub device: &'a burn::prelude::Device,
    /// Synthesis options (`samples` is set per window).
    pub options: crate::pipeline::SynthesisOptions,
    /// Samples per window.
    pub samples: u32,
    /// Stage 1 replaced by the ground-truth palms (OMOMO-GT).
    ground_truth_palms: bool,
    cache: Option<(String, Vec<HumanMotion>)>,
}

impl<'a> PipelineMethod<'a> {
    /// A row running `bundle` with `options`, `samples` samples per window.
    pub fn new(
        name: &str,
        bundle: &'a crate::bundle::ModelBundle,
        device: &'a burn::prelude::Device,
        options: crate::pipeline::SynthesisOptions,
        samples: u32,
    ) -> Self {
        Self {
            name: name.to_string(),
            bundle,
            device,
            options,
            samples,
            ground_truth_palms: false,
            cache: None,
        }
    }

    /// The same row with stage 1 replaced by the window's ground-truth palms
    /// (the paper's OMOMO-GT ablation: how good the body stage is given
    /// perfect hands).
    pub fn with_ground_truth_palms(mut self) -> Self {
        self.ground_truth_palms = true;
        self
    }
}

/// The window's object motion as a 30 fps track.
pub fn window_track(w: &EvalWindow) -> capture_format::ObjectTrack {
    let poses = w
        .poses
        .iter()
        .map(|(q, t)| {
            capture_format::RigidPose::new(
                glam::DQuat::from_xyzw(q.x as f64, q.y as f64, q.z as f64, q.w as f64).normalize(),
                t.as_dvec3(),
            )
        })
        .collect();
    capture_format::ObjectTrack {
        fps: capture_format::SYNTHESIS_FPS,
        segments: vec![capture_format::TrackSegment {
            start_time_s: 0.0,
            poses,
        }],
    }
}

impl Method for PipelineMethod<'_> {
    fn name(&self) -> &str {
        &self.name
    }

    fn sample(&mut self, w: &EvalWindow, sample: u32) -> Result<HumanMotion, String> {
        let cached = self.cache.as_ref().is_some_and(|(name, _)| *name == w.name);
        if !cached {
            let mut options = self.options.clone();
            options.samples = self.samples.max(1) as usize;
            let cancel = std::sync::atomic::AtomicBool::new(false);
            let track = window_track(w);
            let motions = if self.ground_truth_palms {
                let palms: Vec<[glam::Vec3; 2]> =
                    w.gt.joint_positions
                        .iter()
                        .map(|j| [j[22], j[23]])
                        .collect();
                crate::pipeline::synthesize_with_palms(
                    self.bundle,
                    self.device,
                    &track,
                    &w.mesh,
                    &options,
                    &palms,
                    &mut |_| {},
                    &cancel,
                )
            } else {
                crate::pipeline::synthesize(
                    self.bundle,
                    self.device,
                    &track,
                    &w.mesh,
                    &options,
                    &mut |_| {},
                    &cancel,
                )
            }
            .map_err(|e| e.to_string())?;
            self.cache = Some((w.name.clone(), motions));
        }
        self.cache
            .as_ref()
            .and_then(|(_, m)| m.get(sample as usize))
            .cloned()
            .ok_or_else(|| format!("no sample {sample}"))
    }
}
