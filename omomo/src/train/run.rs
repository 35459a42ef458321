//! The training loop of one stage.

use std::time::Instant;

use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;

use crate::data::pcg::Pcg32;
use crate::denoiser::Denoiser;
use crate::normalize::{HAND_DIMS, JointStats};
use crate::schedule::{REFERENCE_TIMESTEPS, Schedule};

use super::checkpoint::{self, CheckpointState};
use super::ema::Ema;
use super::samples::{
    BODY_DIM, CanonWindow, WINDOW, body_vector, frame_mask, hand_vector, object_condition,
};
use super::{ProgressEvent, Stage, TrainConfig, TrainError, TrainProgress};

/// One window as tensors' worth of host data.
#[derive(Debug, Clone)]
struct Sample {
    /// Clean target `[WINDOW × d_feats]`.
    x0: Vec<f32>,
    /// Stage 1: raw object condition `[WINDOW × 3075]` until encoded; stage 2:
    /// the clean body vector again (its hand dims condition).
    cond: Vec<f32>,
    /// `[WINDOW]`.
    mask: Vec<f32>,
}

/// Normalised training and validation windows of one stage.
#[derive(Debug, Clone)]
pub struct TrainData {
    stage: Stage,
    stats: JointStats,
    train: Vec<Sample>,
    val: Vec<Sample>,
}

fn samples(stage: Stage, windows: &[CanonWindow], stats: &JointStats) -> Vec<Sample> {
    windows
        .iter()
        .map(|w| {
            let body = body_vector(w, stats);
            match stage {
                Stage::Palms => Sample {
                    x0: hand_vector(w, stats),
                    cond: object_condition(w),
                    mask: frame_mask(w),
                },
                Stage::Body => Sample {
                    x0: body.clone(),
                    cond: body,
                    mask: frame_mask(w),
                },
            }
        })
        .collect()
}

impl TrainData {
    /// Normalises canonical windows with `stats` (computed on the training
    /// windows; see [`super::samples::joint_stats`]).
    pub fn new(
        stage: Stage,
        train: &[CanonWindow],
        val: &[CanonWindow],
        stats: JointStats,
    ) -> Result<Self, TrainError> {
        if train.is_empty() {
            return Err(TrainError::Data {
                reason: "no training windows".into(),
            });
        }
        if stage == Stage::Palms && train.iter().any(|w| w.bps.is_empty()) {
            return Err(TrainError::Data {
                reason: "stage 1 needs BPS features in every window".into(),
            });
        }
        Ok(Self {
            stage,
            train: samples(stage, train, &stats),
            val: samples(stage, val, &stats),
            stats,
        })
    }

    /// The statistics the targets were normalised with.
    pub fn stats(&self) -> &JointStats {
        &self.stats
    }

    /// Number of training and validation windows.
    pub fn len(&self) -> (usize, usize) {
        (self.train.len(), self.val.len())
    }

    /// Whether there is no training window (never true once built).
    pub fn is_empty(&self) -> bool {
        self.train.is_empty()
    }
}

/// What a finished run hands back.
#[derive(Debug)]
pub struct TrainOutcome {
    /// The EMA weights (what synthesis uses), on the caller's device.
    pub ema_model: Denoiser,
    /// Steps done in total (with resumed runs).
    pub steps_done: usize,
    /// Mean training loss over the last report interval.
    pub final_loss: f32,
    /// Last validation loss (EMA weights).
    pub val_loss: Option<f32>,
    /// Steps per second of this run.
    pub steps_per_s: f64,
    /// Wall time of this run, seconds.
    pub wall_s: f64,
    /// `(step, mean train loss, validation loss)` at every report, including
    /// resumed history.
    pub history: Vec<(usize, f32, Option<f32>)>,
}

/// Stage-1 conditions through the (detached) BPS MLP, `[WINDOW × 259]`
/// each; the raw `[WINDOW × 3075]` conditions are only read.
fn encode_conditions(
    model: &Denoiser,
    samples: &[Sample],
    device: &Device,
) -> Result<Vec<Sample>, TrainError> {
    let plain = model.valid();
    let mut out = Vec::with_capacity(samples.len());
    for chunk in samples.chunks(16) {
        let dim = chunk[0].cond.len() / WINDOW;
        let flat: Vec<f32> = chunk.iter().flat_map(|s| s.cond.iter().copied()).collect();
        let raw = Tensor::<3>::from_data(TensorData::new(flat, [chunk.len(), WINDOW, dim]), device);
        let encoded = plain.encode_condition(raw); // [c, T, 259]
        let [_, _, d] = encoded.dims();
        let values = encoded
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| TrainError::Data {
                reason: format!("reading encoded conditions: {e:?}"),
            })?;
        for (i, s) in chunk.iter().enumerate() {
            out.push(Sample {
                x0: s.x0.clone(),
                cond: values[i * WINDOW * d..(i + 1) * WINDOW * d].to_vec(),
                mask: s.mask.clone(),
            });
        }
    }
    Ok(out)
}

/// One batch on the host: `(x_t, cond, x0, steps, mask)`.
struct Batch {
    x_t: Vec<f32>,
    cond: Vec<f32>,
    x0: Vec<f32>,
    steps: Vec<i64>,
    mask: Vec<f32>,
    rows: usize,
}

fn make_batch(stage: Stage, samples: &[&Sample], schedule: &Schedule, rng: &mut Pcg32) -> Batch {
    let rows = samples.len();
    let d = samples[0].x0.len() / WINDOW;
    let mut b = Batch {
        x_t: Vec::with_capacity(rows * WINDOW * d),
        cond: Vec::new(),
        x0: Vec::with_capacity(rows * WINDOW * d),
        steps: Vec::with_capacity(rows),
        mask: Vec::with_capacity(rows * WINDOW),
        rows,
    };
    for s in samples {
        let t = rng.index(schedule.steps());
        let (a, sigma) = (
            schedule.sqrt_alphas_cumprod[t] as f32,
            schedule.sqrt_one_minus_alphas_cumprod[t] as f32,
        );
        b.steps.push(t as i64);
        for &x in &s.x0 {
            b.x_t.push(a * x + sigma * rng.normal());
        }
        b.x0.extend_from_slice(&s.x0);
        b.mask.extend_from_slice(&s.mask);
        match stage {
            Stage::Palms => b.cond.extend_from_slice(&s.cond),
            Stage::Body => {
                // Known hands, fresh Gaussian noise elsewhere
                // (`x*(1-mask) + mask*N(0,1)`, mask = 1 outside dims 66..72).
                for frame in s.cond.chunks(BODY_DIM) {
                    for (k, &v) in frame.iter().enumerate() {
                        b.cond.push(if HAND_DIMS.contains(&k) {
                            v
                        } else {
                            rng.normal()
                        });
                    }
                }
            }
        }
    }
    b
}

fn to_tensors(
    b: &Batch,
    device: &Device,
) -> (Tensor<3>, Tensor<3>, Tensor<3>, Tensor<1, Int>, Tensor<2>) {
    let d = b.x0.len() / (b.rows * WINDOW);
    let dc = b.cond.len() / (b.rows * WINDOW);
    let f3 = |v: &Vec<f32>, w: usize| {
        Tensor::<3>::from_data(TensorData::new(v.clone(), [b.rows, WINDOW, w]), device)
    };
    (
        f3(&b.x_t, d),
        f3(&b.cond, dc),
        f3(&b.x0, d),
        Tensor::<1, Int>::from_data(TensorData::new(b.steps.clone(), [b.rows]), device),
        Tensor::<2>::from_data(TensorData::new(b.mask.clone(), [b.rows, WINDOW]), device),
    )
}

/// Masked L1 averaged over every entry (padding stays in the denominator).
fn l1(pred: Tensor<3>, x0: Tensor<3>, mask: Tensor<2>) -> Tensor<1> {
    let mask = mask.unsqueeze_dim::<3>(2); // [B, T, 1]
    ((pred - x0).abs() * mask).mean()
}

fn scalar(t: Tensor<1>) -> f32 {
    t.into_scalar::<f32>()
}

/// Validation loss of `model` on `val` with fixed timesteps and noise.
fn validate(
    stage: Stage,
    model: &Denoiser,
    val: &[Sample],
    schedule: &Schedule,
    seed: u64,
    batch: usize,
    device: &Device,
) -> Option<f32> {
    if val.is_empty() {
        return None;
    }
    let mut rng = Pcg32::new(seed, 0x7a1);
    let (mut sum, mut n) = (0.0_f64, 0usize);
    for chunk in val.chunks(batch) {
        let refs: Vec<&Sample> = chunk.iter().collect();
        let b = make_batch(stage, &refs, schedule, &mut rng);
        let (x_t, cond, x0, steps, mask) = to_tensors(&b, device);
        let pred = model.forward_encoded(x_t, cond, steps, Some(mask.clone()));
        sum += scalar(l1(pred, x0, mask)) as f64 * chunk.len() as f64;
        n += chunk.len();
    }
    Some((sum / n as f64) as f32)
}

fn check(cfg: &TrainConfig, data: &TrainData) -> Result<(), TrainError> {
    let want = match cfg.stage {
        Stage::Palms => 6,
        Stage::Body => BODY_DIM,
    };
    if cfg.model.d_feats != want {
        return Err(TrainError::Config {
            field: "model.d_feats",
            reason: format!(
                "stage {} needs {want}, got {}",
                cfg.stage.number(),
                cfg.model.d_feats
            ),
        });
    }
    if (cfg.stage == Stage::Palms) != cfg.model.bps.is_some() {
        return Err(TrainError::Config {
            field: "model.bps",
            reason: "stage 1 needs the BPS MLP and stage 2 must not have it".into(),
        });
    }
    if cfg.model.train_bps_encoder {
        return Err(TrainError::Config {
            field: "model.train_bps_encoder",
            reason: "the trainer pre-encodes BPS through the frozen MLP (the reference's detach)"
                .into(),
        });
    }
    if data.stage != cfg.stage {
        return Err(TrainError::Config {
            field: "stage",
            reason: format!("data was built for stage {}", data.stage.number()),
        });
    }
    if cfg.batch_size == 0 || cfg.model.max_timesteps < WINDOW + 1 {
        return Err(TrainError::Config {
            field: "batch_size / max_timesteps",
            reason: format!(
                "batch {} and max_timesteps {} (need ≥ 1 and ≥ {})",
                cfg.batch_size,
                cfg.model.max_timesteps,
                WINDOW + 1
            ),
        });
    }
    Ok(())
}

/// Trains one stage on `device` (autodiff is enabled on it here), reporting
/// through `progress`. Resumes from `cfg.checkpoint_dir` when a checkpoint
/// is there; writes one every `checkpoint_every` steps and at the end.
pub fn train_stage(
    cfg: &TrainConfig,
    data: &TrainData,
    device: &Device,
    progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, TrainError> {
    check(cfg, data)?;
    let ad = device.clone().autodiff();
    ad.seed(cfg.seed);
    let schedule = Schedule::cosine(REFERENCE_TIMESTEPS);
    let resumed = match &cfg.checkpoint_dir {
        Some(dir) => checkpoint::load(dir, cfg, &ad)?,
        None => None,
    };
    let (mut model, mut optim, mut ema, mut state) = match resumed {
        Some(r) => r,
        None => {
            let mut model = cfg.model.init(&ad);
            // Parameters initialise lazily: materialise them now, before any
            // other random draw (burn.md §6).
            let _ = super::ema::parameters(&model);
            if let Some(path) = &cfg.init_weights {
                model = crate::bundle::load_weights_into(model, path).map_err(|e| {
                    TrainError::Checkpoint {
                        path: path.clone(),
                        message: format!("initial weights: {e}"),
                    }
                })?;
            }
            let optim = AdamConfig::new().with_epsilon(1e-8).init();
            (model, optim, Ema::new(cfg.ema), CheckpointState::new(cfg))
        }
    };
    let (train, val) = match cfg.stage {
        Stage::Palms => (
            encode_conditions(&model, &data.train, device)?,
            encode_conditions(&model, &data.val, device)?,
        ),
        Stage::Body => (data.train.clone(), data.val.clone()),
    };
    let mut rng = Pcg32::new(
        cfg.seed ^ (state.step as u64).wrapping_mul(0x9E37_79B9),
        0xba7c,
    );
    let started = Instant::now();
    let start_step = state.step;
    let (mut loss_sum, mut loss_n, mut last_loss) = (0.0_f64, 0usize, f32::NAN);
    let mut val_loss = state.history.last().and_then(|h| h.2);
    let report = |state: &CheckpointState,
                  event,
                  last: f32,
                  mean: f32,
                  val: Option<f32>,
                  progress: &mut dyn FnMut(&TrainProgress)| {
        let elapsed = started.elapsed().as_secs_f64();
        progress(&TrainProgress {
            stage: cfg.stage,
            event,
            step: state.step,
            steps: cfg.steps,
            loss: last,
            mean_loss: mean,
            val_loss: val,
            steps_per_s: (state.step - start_step) as f64 / elapsed.max(1e-9),
            elapsed_s: elapsed,
        });
    };
    while state.step < cfg.steps {
        if cfg
            .max_wall_s
            .is_some_and(|m| started.elapsed().as_secs_f64() >= m)
        {
            break;
        }
        let picks: Vec<&Sample> = (0..cfg.batch_size)
            .map(|_| &train[rng.index(train.len())])
            .collect();
        let batch = make_batch(cfg.stage, &picks, &schedule, &mut rng);
        let (x_t, cond, x0, steps, mask) = to_tensors(&batch, &ad);
        let pred = model.forward_encoded(x_t, cond, steps, Some(mask.clone()));
        let loss = l1(pred, x0, mask);
        let value = scalar(loss.clone());
        if value.is_finite() {
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optim.step(cfg.learning_rate, model, grads);
            ema.update(&model);
            loss_sum += value as f64;
            loss_n += 1;
            last_loss = value;
        }
        state.step += 1;
        let step = state.step;
        if cfg.val_every > 0 && step % cfg.val_every == 0 {
            let ema_model = ema.model(&model);
            val_loss = validate(
                cfg.stage,
                &ema_model,
                &val,
                &schedule,
                cfg.seed,
                cfg.batch_size,
                device,
            );
            report(
                &state,
                ProgressEvent::Validation,
                last_loss,
                last_loss,
                val_loss,
                progress,
            );
        }
        if step % cfg.log_every.max(1) == 0 {
            let mean = (loss_sum / loss_n.max(1) as f64) as f32;
            state.history.push((step, mean, val_loss));
            report(
                &state,
                ProgressEvent::Step,
                last_loss,
                mean,
                val_loss,
                progress,
            );
            loss_sum = 0.0;
            loss_n = 0;
        }
        if let Some(dir) = &cfg.checkpoint_dir
            && cfg.checkpoint_every > 0
            && step % cfg.checkpoint_every == 0
        {
            state.wall_s += started.elapsed().as_secs_f64() - state.wall_mark;
            state.wall_mark = started.elapsed().as_secs_f64();
            checkpoint::save(dir, &model, &optim, &ema, &state)?;
            report(
                &state,
                ProgressEvent::Checkpoint,
                last_loss,
                last_loss,
                val_loss,
                progress,
            );
        }
    }
    let ema_model = ema.model(&model);
    val_loss = validate(
        cfg.stage,
        &ema_model,
        &val,
        &schedule,
        cfg.seed,
        cfg.batch_size,
        device,
    )
    .or(val_loss);
    if loss_n > 0 {
        let mean = (loss_sum / loss_n as f64) as f32;
        state.history.push((state.step, mean, val_loss));
    }
    if let Some(dir) = &cfg.checkpoint_dir {
        state.wall_s += started.elapsed().as_secs_f64() - state.wall_mark;
        state.wall_mark = started.elapsed().as_secs_f64();
        checkpoint::save(dir, &model, &optim, &ema, &state)?;
    }
    let final_loss = state.history.last().map(|h| h.1).unwrap_or(f32::NAN);
    report(
        &state,
        ProgressEvent::Done,
        last_loss,
        final_loss,
        val_loss,
        progress,
    );
    let wall_s = started.elapsed().as_secs_f64();
    Ok(TrainOutcome {
        ema_model: ema_model.to_device(device),
        steps_done: state.step,
        final_loss,
        val_loss,
        steps_per_s: (state.step - start_step) as f64 / wall_s.max(1e-9),
        wall_s,
        history: state.history,
    })
}
