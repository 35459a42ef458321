//! [`OmomoRunner`]: the production [`JobRunner`] — the OMOMO two-stage
//! pipeline on a model bundle, then the `motion-format` writers for every
//! requested file.
//!
//! The bundle is loaded once and shared by all runs. When it cannot be
//! loaded (missing directory, bad weights) the server still starts:
//! `/readyz` says why, submits answer 503 `model_unavailable`, and loading
//! is tried again at most every [`RELOAD_EVERY`].

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use burn::prelude::Device;
use motion_format::HumanMotion;
use omomo::bundle::ModelBundle;
use omomo::contact::ContactMode;
use omomo::pipeline::{PipelineError, Progress, Stage, SynthesisOptions, synthesize};
use omomo::sampler::SamplerKind;

use crate::api::{ContactModeName, OutputFormat, SamplerName};
use crate::jobs::runner::{
    JobRunner, ModelInfo, ModelLookup, RunError, RunInput, RunOutput, RunProgress,
};

/// The model name the shipped bundle is served under.
pub const DEFAULT_MODEL: &str = "default";

/// Least time between two attempts to load a bundle that failed.
pub const RELOAD_EVERY: Duration = Duration::from_secs(10);

enum Bundle {
    Loaded(Arc<ModelBundle>),
    Failed { message: String, at: Instant },
}

/// Runs jobs with the OMOMO pipeline on one model bundle.
pub struct OmomoRunner {
    model_dir: PathBuf,
    device: Device,
    bundle: Mutex<Bundle>,
}

impl OmomoRunner {
    /// A runner for the bundle in `model_dir` on the CPU (`flex`) device;
    /// loads it now.
    pub fn new(model_dir: &Path) -> Self {
        Self::with_device(model_dir, Device::flex())
    }

    /// A runner for the bundle in `model_dir` on `device`; loads it now.
    pub fn with_device(model_dir: &Path, device: Device) -> Self {
        let bundle = Mutex::new(load(model_dir, &device));
        if let Bundle::Failed { message, .. } = &*bundle.lock().unwrap_or_else(|p| p.into_inner()) {
            tracing::warn!(model_dir = %model_dir.display(), %message, "model bundle not loaded");
        }
        Self {
            model_dir: model_dir.to_path_buf(),
            device,
            bundle,
        }
    }

    fn bundle(&self) -> Result<Arc<ModelBundle>, String> {
        let mut slot = self.bundle.lock().unwrap_or_else(|p| p.into_inner());
        if let Bundle::Failed { at, .. } = &*slot
            && at.elapsed() >= RELOAD_EVERY
        {
            *slot = load(&self.model_dir, &self.device);
        }
        match &*slot {
            Bundle::Loaded(bundle) => Ok(bundle.clone()),
            Bundle::Failed { message, .. } => Err(message.clone()),
        }
    }
}

fn load(dir: &Path, device: &Device) -> Bundle {
    match ModelBundle::load(dir, device) {
        Ok(bundle) => Bundle::Loaded(Arc::new(bundle)),
        Err(e) => Bundle::Failed {
            message: e.to_string(),
            at: Instant::now(),
        },
    }
}

impl JobRunner for OmomoRunner {
    fn model(&self, name: &str) -> Result<ModelInfo, ModelLookup> {
        if name != DEFAULT_MODEL {
            return Err(ModelLookup::Unknown);
        }
        let bundle = self.bundle().map_err(ModelLookup::Unavailable)?;
        let (default_sampler, default_ddim_steps) = match bundle.sampler.kind {
            SamplerKind::Ddpm => (SamplerName::Ddpm, 50),
            SamplerKind::Ddim { steps } => (SamplerName::Ddim, steps as u32),
        };
        Ok(ModelInfo {
            schedule_steps: bundle.schedule.steps() as u32,
            default_sampler,
            default_ddim_steps,
        })
    }

    fn readiness(&self) -> Vec<Result<String, String>> {
        vec![match self.bundle() {
            Ok(bundle) => Ok(format!("model {DEFAULT_MODEL}: {} loaded", bundle.id)),
            Err(message) => Err(format!(
                "model {DEFAULT_MODEL}: {} does not load: {message}",
                self.model_dir.display()
            )),
        }]
    }

    fn run(
        &self,
        input: RunInput<'_>,
        progress: &mut dyn FnMut(RunProgress),
        stop: &AtomicBool,
    ) -> Result<Vec<RunOutput>, RunError> {
        let bundle = self.bundle().map_err(|message| RunError::Transient {
            code: "model_unavailable",
            message,
        })?;
        let spec = input.spec;
        let options = SynthesisOptions {
            sampler: match spec.sampler {
                SamplerName::Ddpm => SamplerKind::Ddpm,
                SamplerName::Ddim => SamplerKind::Ddim {
                    steps: spec.steps as usize,
                },
            },
            samples: spec.samples as usize,
            seed: spec.seed,
            contact_mode: match spec.contact_mode {
                ContactModeName::Hysteresis => ContactMode::default(),
                ContactModeName::Reference => ContactMode::Reference,
                ContactModeName::Off => ContactMode::Off,
            },
            segment: spec.segment.map(|s| s as usize),
            stage1_candidates: bundle.sampler.stage1_candidates,
            stage1_pick: bundle.sampler.stage1_pick,
        };
        let mut on_progress = |p: Progress| progress(run_progress(&p));
        let motions = synthesize(
            &bundle,
            &self.device,
            input.track,
            input.mesh,
            &options,
            &mut on_progress,
            stop,
        )
        .map_err(pipeline_error)?;
        let files = motions.len() * spec.formats.len();
        let mut outputs = Vec::with_capacity(files);
        for (sample, motion) in motions.iter().enumerate() {
            for &format in &spec.formats {
                progress(RunProgress {
                    stage: "writing",
                    window: 0,
                    windows: 1,
                    step: outputs.len() as u32,
                    steps: files as u32,
                    fraction: 1.0,
                });
                outputs.push(RunOutput {
                    sample: sample as u32,
                    format,
                    bytes: write(motion, format)?,
                });
            }
        }
        Ok(outputs)
    }
}

fn write(motion: &HumanMotion, format: OutputFormat) -> Result<Vec<u8>, RunError> {
    let mut bytes = Vec::new();
    let result = match format {
        OutputFormat::Json => motion_format::write_json(motion, &mut bytes),
        OutputFormat::Glb => motion_format::write_glb(motion, &mut bytes),
        OutputFormat::Bvh => motion_format::write_bvh(motion, &mut bytes),
        OutputFormat::Npz => motion_format::write_npz(motion, &mut bytes),
    };
    result.map_err(|e| RunError::Permanent {
        code: "export_failed",
        message: format!("writing {}: {e}", format.ext()),
    })?;
    Ok(bytes)
}

fn pipeline_error(err: PipelineError) -> RunError {
    let message = err.to_string();
    match err {
        PipelineError::Canceled => RunError::Stopped,
        PipelineError::NoSegment { .. } => RunError::Permanent {
            code: "invalid_segment",
            message,
        },
        PipelineError::Window(_) => RunError::Permanent {
            code: "capture_too_short",
            message,
        },
        PipelineError::Bundle { .. } => RunError::Permanent {
            code: "model_mismatch",
            message,
        },
        _ => RunError::Permanent {
            code: "synthesis_failed",
            message,
        },
    }
}

/// A pipeline progress report as the job's progress: stage name and the
/// overall fraction done. Stage weights: the two samplers do nearly all the
/// work; BPS, contact and stitching are quick. Stitching is reported on the
/// last window, so it takes the last 2 % of that window's share. Shares are
/// whole thousandths of a window, so where one stage ends the next starts
/// at exactly the same fraction and the fraction never goes back.
pub fn run_progress(p: &Progress) -> RunProgress {
    // (name, thousandths of the window before the stage, the stage's share)
    let (name, before, share) = match p.stage {
        Stage::Bps => ("bps", 0.0, 20.0),
        Stage::Stage1 => ("hands", 20.0, 470.0),
        Stage::Contact => ("contact", 490.0, 20.0),
        Stage::Stage2 => ("body", 510.0, 470.0),
        Stage::Stitch => ("stitch", 980.0, 20.0),
    };
    let windows = p.windows.max(1) as f64;
    let within = if p.steps == 0 {
        0.0
    } else {
        p.step as f64 / p.steps as f64
    };
    let fraction = (p.window as f64 * 1000.0 + before + share * within) / (windows * 1000.0);
    RunProgress {
        stage: name,
        window: p.window as u32,
        windows: p.windows as u32,
        step: p.step as u32,
        steps: p.steps as u32,
        fraction: fraction.min(1.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reports of a whole pipeline run, in the order `synthesize` makes
    /// them: per window BPS, hands, contact, body; then stitching on the
    /// last window.
    fn pipeline_reports(windows: usize, steps: usize) -> Vec<Progress> {
        let mut reports = Vec::new();
        let mut push = |stage, window, step, steps| {
            reports.push(Progress {
                stage,
                window,
                windows,
                step,
                steps,
            })
        };
        for w in 0..windows {
            push(Stage::Bps, w, 0, 1);
            push(Stage::Bps, w, 1, 1);
            for s in 0..=steps {
                push(Stage::Stage1, w, s, steps);
            }
            push(Stage::Contact, w, 0, 1);
            push(Stage::Contact, w, 1, 1);
            for s in 0..=steps {
                push(Stage::Stage2, w, s, steps);
            }
        }
        push(Stage::Stitch, windows - 1, 0, 1);
        push(Stage::Stitch, windows - 1, 1, 1);
        reports
    }

    #[test]
    fn progress_only_goes_up_and_ends_at_one() {
        for windows in [1, 2, 4, 7, 10, 14] {
            let fractions: Vec<f64> = pipeline_reports(windows, 3)
                .iter()
                .map(|p| run_progress(p).fraction)
                .collect();
            for pair in fractions.windows(2) {
                assert!(pair[0] <= pair[1], "{windows} windows: {fractions:?}");
            }
            assert_eq!(fractions[0], 0.0);
            assert_eq!(*fractions.last().unwrap(), 1.0, "{fractions:?}");
        }
    }
}
