//! The paper's metrics (`evaluation_metrics.py:compute_metrics` of
//! `omomo_release`, `shared/spec/omomo.md` §7), on joints24 positions in
//! metres; errors are reported in millimetres like the paper.

use glam::{Mat3, Quat, Vec3};
use motion_format::JOINT_COUNT;

/// Joint positions of one frame.
pub type Joints = [Vec3; JOINT_COUNT];

fn mean(values: impl Iterator<Item = f32>) -> f32 {
    let (sum, n) = values.fold((0.0_f64, 0usize), |(s, n), v| (s + v as f64, n + 1));
    if n == 0 { 0.0 } else { (sum / n as f64) as f32 }
}

/// Hand JPE (mm): mean L2 between predicted and true palms (joints 22, 23),
/// both hands averaged.
pub fn hand_jpe_mm(pred: &[Joints], gt: &[Joints]) -> f32 {
    1000.0
        * mean(
            pred.iter()
                .zip(gt)
                .flat_map(|(p, g)| [22, 23].map(|j| p[j].distance(g[j]))),
        )
}

/// Hand JPE (mm) over the frames where `keep` is true (e.g. the true
/// contact frames); 0 when none is.
pub fn hand_jpe_where_mm(pred: &[Joints], gt: &[Joints], keep: &[bool]) -> f32 {
    1000.0
        * mean(
            pred.iter()
                .zip(gt)
                .zip(keep)
                .filter(|(_, k)| **k)
                .flat_map(|((p, g), _)| [22, 23].map(|j| p[j].distance(g[j]))),
        )
}

/// MPJPE (mm): mean L2 over all 24 joints after subtracting each motion's
/// own root (joint 0).
pub fn mpjpe_mm(pred: &[Joints], gt: &[Joints]) -> f32 {
    1000.0
        * mean(
            pred.iter().zip(gt).flat_map(|(p, g)| {
                (0..JOINT_COUNT).map(move |j| (p[j] - p[0]).distance(g[j] - g[0]))
            }),
        )
}

/// MPVPE (mm): mean L2 over all body-mesh vertices after subtracting each
/// motion's own root joint position (`roots`), like MPJPE. `None` when the
/// meshes do not correspond (different vertex counts).
pub fn mpvpe_mm(
    pred: &[Vec<Vec3>],
    pred_roots: &[Vec3],
    gt: &[Vec<Vec3>],
    gt_roots: &[Vec3],
) -> Option<f32> {
    if pred.iter().zip(gt).any(|(p, g)| p.len() != g.len()) {
        return None;
    }
    Some(
        1000.0
            * mean(
                pred.iter()
                    .zip(pred_roots)
                    .zip(gt.iter().zip(gt_roots))
                    .flat_map(|((p, pr), (g, gr))| {
                        p.iter()
                            .zip(g)
                            .map(move |(p, g)| (*p - *pr).distance(*g - *gr))
                    }),
            ),
    )
}

/// T_root (mm): mean L2 of the root position.
pub fn root_translation_mm(pred: &[Joints], gt: &[Joints]) -> f32 {
    1000.0 * mean(pred.iter().zip(gt).map(|(p, g)| p[0].distance(g[0])))
}

/// O_root: mean over frames of `‖I − R_pred R_gt⁻¹‖_F` of the root's global
/// rotation (unitless, 0..2√2).
pub fn root_orientation(pred: &[Quat], gt: &[Quat]) -> f32 {
    mean(pred.iter().zip(gt).map(|(p, g)| {
        let m = Mat3::IDENTITY - Mat3::from_quat(*p) * Mat3::from_quat(*g).transpose();
        m.to_cols_array().iter().map(|v| v * v).sum::<f32>().sqrt()
    }))
}

/// Per-frame contact: either palm within `threshold` of any object vertex
/// (`vertices[t]` are the moved vertices of frame `t`).
pub fn contact_labels(joints: &[Joints], vertices: &[Vec<Vec3>], threshold: f32) -> Vec<bool> {
    joints
        .iter()
        .zip(vertices)
        .map(|(j, verts)| {
            [22, 23].iter().any(|&h| {
                verts
                    .iter()
                    .any(|v| v.distance_squared(j[h]) < threshold * threshold)
            })
        })
        .collect()
}

/// Contact agreement of one sequence.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct ContactScores {
    /// TP / (TP + FP); 0 when nothing is predicted in contact.
    pub precision: f32,
    /// TP / (TP + FN); 0 when nothing is in contact in the ground truth.
    pub recall: f32,
    /// 2PR / (P + R); 0 when both are 0.
    pub f1: f32,
    /// (TP + TN) / frames.
    pub accuracy: f32,
}

/// Precision, recall, F1 and accuracy of predicted against true labels.
pub fn contact_scores(pred: &[bool], gt: &[bool]) -> ContactScores {
    let (mut tp, mut fp, mut tn, mut fneg) = (0usize, 0usize, 0usize, 0usize);
    for (&p, &g) in pred.iter().zip(gt) {
        match (p, g) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, false) => tn += 1,
            (false, true) => fneg += 1,
        }
    }
    let precision = if tp + fp == 0 {
        0.0
    } else {
        tp as f32 / (tp + fp) as f32
    };
    let recall = if tp + fneg == 0 {
        0.0
    } else {
        tp as f32 / (tp + fneg) as f32
    };
    let f1 = if precision + recall == 0.0 {
        0.0
    } else {
        2.0 * precision * recall / (precision + recall)
    };
    let n = tp + fp + tn + fneg;
    ContactScores {
        precision,
        recall,
        f1,
        accuracy: if n == 0 {
            0.0
        } else {
            (tp + tn) as f32 / n as f32
        },
    }
}

/// DBSCAN on scalars: cluster labels (`-1` = noise), as scikit-learn's
/// `DBSCAN(eps, min_samples)` with the Euclidean metric (a point counts
/// itself among its neighbours; borders join the first cluster that reaches
/// them in index order).
pub fn dbscan_1d(values: &[f32], eps: f32, min_samples: usize) -> Vec<i32> {
    let n = values.len();
    let neighbours: Vec<Vec<usize>> = (0..n)
        .map(|i| {
            (0..n)
                .filter(|&j| (values[i] - values[j]).abs() <= eps)
                .collect()
        })
        .collect();
    let core: Vec<bool> = neighbours
        .iter()
        .map(|nb| nb.len() >= min_samples)
        .collect();
    let mut labels = vec![-1_i32; n];
    let mut next = 0;
    for i in 0..n {
        if labels[i] != -1 || !core[i] {
            continue;
        }
        labels[i] = next;
        let mut stack = vec![i];
        while let Some(p) = stack.pop() {
            for &q in &neighbours[p] {
                if labels[q] == -1 {
                    labels[q] = next;
                    if core[q] {
                        stack.push(q);
                    }
                }
            }
        }
        next += 1;
    }
    labels
}

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    let n = v.len();
    if n == 0 {
        return 0.0;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// HuMoR's floor estimate (`determine_floor_height_and_contacts`): toes
/// (joints 10, 11) are static where their per-frame displacement is below
/// 5 mm (the last frame repeats the last displacement); the static heights
/// are clustered with DBSCAN(eps 5 mm, 3 samples) and the floor is the
/// smallest median over the groups — the noise group included, as HuMoR's
/// loop over `np.unique(labels)` does. 0 when no toe is static.
pub fn floor_height(joints: &[Joints]) -> f32 {
    let n = joints.len();
    let mut heights = Vec::new();
    for toe in [10, 11] {
        let disp: Vec<f32> = (0..n)
            .map(|t| {
                let (a, b) = if t + 1 < n {
                    (t, t + 1)
                } else {
                    (t.saturating_sub(1), t)
                };
                joints[b][toe].distance(joints[a][toe])
            })
            .collect();
        for t in 0..n {
            // A one-frame sequence has no displacement: its toes count as static.
            if disp[t] < 0.005 {
                heights.push(joints[t][toe].z);
            }
        }
    }
    if heights.is_empty() {
        return 0.0;
    }
    let labels = dbscan_1d(&heights, 0.005, 3);
    let mut groups: Vec<i32> = labels.clone();
    groups.sort_unstable();
    groups.dedup();
    groups
        .into_iter()
        .map(|g| {
            median(
                heights
                    .iter()
                    .zip(&labels)
                    .filter(|(_, l)| **l == g)
                    .map(|(h, _)| *h)
                    .collect(),
            )
        })
        .fold(f32::INFINITY, f32::min)
}

/// Foot sliding with a known floor height (`compute_foot_sliding_for_smpl`):
/// for ankles (7, 8; H = 8 cm) and toes (10, 11; H = 4 cm), over frame pairs
/// `(t, t+1)` whose height at `t` is below H, sum `|‖Δxy‖ (2 − 2^(h_t/H))|`;
/// divide by the frame count, ×1000, average the four joints.
pub fn foot_sliding_with_floor(joints: &[Joints], floor: f32) -> f32 {
    let n = joints.len();
    if n == 0 {
        return 0.0;
    }
    let per_joint = |j: usize, h_max: f32| {
        let mut sum = 0.0_f64;
        for t in 0..n.saturating_sub(1) {
            let h = joints[t][j].z - floor;
            if h < h_max {
                let d = (joints[t + 1][j] - joints[t][j]).truncate().length();
                sum += (d * (2.0 - 2f32.powf(h / h_max))).abs() as f64;
            }
        }
        (sum / n as f64 * 1000.0) as f32
    };
    (per_joint(7, 0.08) + per_joint(8, 0.08) + per_joint(10, 0.04) + per_joint(11, 0.04)) / 4.0
}

/// Foot sliding with the floor estimated from the motion itself (the paper
/// estimates it separately for prediction and ground truth).
pub fn foot_sliding(joints: &[Joints]) -> f32 {
    foot_sliding_with_floor(joints, floor_height(joints))
}
