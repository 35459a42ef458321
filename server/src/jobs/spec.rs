//! [`JobSpec`]: a job's parameters after validation and defaults, as stored
//! in `synthesis_jobs.spec_json` (a versioned database schema, not a wire type).

use serde::{Deserialize, Serialize};

use crate::api::{ContactModeName, CreateJobRequest, JobParameters, OutputFormat, SamplerName};
use crate::config::LimitsConfig;
use crate::error::AppError;
use crate::jobs::runner::{ModelInfo, ModelLookup};

/// Largest seed handed out: 2^53 − 1, so that JavaScript clients read it
/// back exactly.
const MAX_SEED: u64 = (1 << 53) - 1;

/// Validated job parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    /// Schema version of this JSON (1).
    pub version: u32,
    /// Model bundle name.
    pub model: String,
    /// Sampler.
    pub sampler: SamplerName,
    /// Denoising steps per stage (the full schedule for DDPM).
    pub steps: u32,
    /// Samples to draw.
    pub samples: u32,
    /// Seed of sample 0; sample `i` uses `seed + i`.
    pub seed: u64,
    /// Contact handling.
    pub contact_mode: ContactModeName,
    /// Formats to write per sample, sorted, without duplicates.
    pub formats: Vec<OutputFormat>,
    /// Track segment, or the longest when `None`.
    pub segment: Option<u32>,
}

impl JobSpec {
    /// Validates a request against the limits and the model it names.
    /// `model` looks a model up by name; `random_seed` is used when the
    /// request has no seed.
    pub fn from_request(
        req: &CreateJobRequest,
        limits: &LimitsConfig,
        model: impl Fn(&str) -> Result<ModelInfo, ModelLookup>,
        random_seed: u64,
    ) -> Result<Self, AppError> {
        let info = model(&req.model).map_err(|lookup| match lookup {
            ModelLookup::Unknown => {
                AppError::unprocessable("unknown_model", format!("no model named {:?}", req.model))
            }
            ModelLookup::Unavailable(why) => AppError::Unavailable {
                code: "model_unavailable",
                detail: format!("model {:?} cannot be loaded: {why}", req.model),
            },
        })?;
        let sampler = req.sampler.unwrap_or(info.default_sampler);
        let steps = match sampler {
            SamplerName::Ddpm => info.schedule_steps,
            SamplerName::Ddim => {
                let steps = req.steps.unwrap_or(info.default_ddim_steps);
                let max = limits.max_steps.min(info.schedule_steps);
                if !(1..=max).contains(&steps) {
                    return Err(AppError::unprocessable(
                        "invalid_steps",
                        format!("ddim steps must be between 1 and {max}, got {steps}"),
                    ));
                }
                steps
            }
        };
        if !(1..=limits.max_samples).contains(&req.samples) {
            return Err(AppError::unprocessable(
                "invalid_samples",
                format!(
                    "samples must be between 1 and {}, got {}",
                    limits.max_samples, req.samples
                ),
            ));
        }
        let mut formats = req.formats.clone();
        formats.sort();
        formats.dedup();
        if formats.is_empty() {
            return Err(AppError::unprocessable(
                "no_formats",
                "formats must name at least one of json, glb, bvh, npz",
            ));
        }
        let seed = match req.seed {
            Some(seed) if seed > MAX_SEED => {
                return Err(AppError::unprocessable(
                    "invalid_seed",
                    format!("seed must be at most {MAX_SEED}"),
                ));
            }
            Some(seed) => seed,
            None => random_seed & MAX_SEED,
        };
        Ok(Self {
            version: 1,
            model: req.model.clone(),
            sampler,
            steps,
            samples: req.samples,
            seed,
            contact_mode: req.contact_mode,
            formats,
            segment: req.segment,
        })
    }

    /// The wire form.
    pub fn parameters(&self) -> JobParameters {
        JobParameters {
            model: self.model.clone(),
            sampler: self.sampler,
            steps: self.steps,
            samples: self.samples,
            seed: self.seed,
            contact_mode: self.contact_mode,
            formats: self.formats.clone(),
            segment: self.segment,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(json: &str) -> CreateJobRequest {
        serde_json::from_str(json).unwrap()
    }

    fn model(name: &str) -> Result<ModelInfo, ModelLookup> {
        match name {
            "default" => Ok(ModelInfo {
                schedule_steps: 1000,
                default_sampler: SamplerName::Ddim,
                default_ddim_steps: 50,
            }),
            "broken" => Err(ModelLookup::Unavailable("weights missing".into())),
            _ => Err(ModelLookup::Unknown),
        }
    }

    #[test]
    fn defaults_fill_in_and_formats_are_normalised() {
        let limits = LimitsConfig::default();
        let spec = JobSpec::from_request(
            &request(r#"{"capture_id":"cap_1","formats":["npz","json","npz"]}"#),
            &limits,
            model,
            u64::MAX,
        )
        .unwrap();
        assert_eq!(spec.model, "default");
        assert_eq!(spec.sampler, SamplerName::Ddim);
        assert_eq!(spec.steps, 50);
        assert_eq!(spec.samples, 1);
        assert_eq!(spec.seed, MAX_SEED);
        assert_eq!(spec.formats, vec![OutputFormat::Json, OutputFormat::Npz]);
        let ddpm = JobSpec::from_request(
            &request(r#"{"capture_id":"c","sampler":"ddpm","steps":3}"#),
            &limits,
            model,
            0,
        )
        .unwrap();
        assert_eq!((ddpm.sampler, ddpm.steps), (SamplerName::Ddpm, 1000));
        let all = JobSpec::from_request(
            &request(r#"{"capture_id":"c","sampler":"ddim","steps":20,"seed":7}"#),
            &limits,
            model,
            0,
        )
        .unwrap();
        assert_eq!(all.steps, 20);
        assert_eq!(all.seed, 7);
        assert_eq!(all.formats, OutputFormat::ALL.to_vec());
        let back: JobSpec = serde_json::from_str(&serde_json::to_string(&all).unwrap()).unwrap();
        assert_eq!(back, all);
    }

    #[test]
    fn out_of_range_requests_name_their_field() {
        let limits = LimitsConfig::default();
        let cases = [
            (r#"{"capture_id":"c","model":"big"}"#, "unknown_model"),
            (
                r#"{"capture_id":"c","sampler":"ddim","steps":0}"#,
                "invalid_steps",
            ),
            (
                r#"{"capture_id":"c","sampler":"ddim","steps":5000}"#,
                "invalid_steps",
            ),
            (r#"{"capture_id":"c","samples":0}"#, "invalid_samples"),
            (r#"{"capture_id":"c","samples":99}"#, "invalid_samples"),
            (r#"{"capture_id":"c","formats":[]}"#, "no_formats"),
            (
                r#"{"capture_id":"c","seed":9007199254740992}"#,
                "invalid_seed",
            ),
        ];
        for (json, code) in cases {
            let err = JobSpec::from_request(&request(json), &limits, model, 0).unwrap_err();
            assert_eq!(err.code(), code, "{json}");
            assert_eq!(err.status().as_u16(), 422, "{json}");
        }
        let err = JobSpec::from_request(
            &request(r#"{"capture_id":"c","model":"broken"}"#),
            &limits,
            model,
            0,
        )
        .unwrap_err();
        assert_eq!(
            (err.status().as_u16(), err.code()),
            (503, "model_unavailable")
        );
    }
}

/// Checks at submit time that the capture can run with `segment`, from its
/// stored report (`segments[].frames` at the synthesis rate), so that a
/// client learns at once instead of from a failed job. The run checks again.
pub fn check_capture_fits(
    segment: Option<u32>,
    report: &serde_json::Value,
) -> Result<(), AppError> {
    let frames: Vec<u64> = report["segments"]
        .as_array()
        .map(|segments| {
            segments
                .iter()
                .filter_map(|s| s["frames"].as_u64())
                .collect()
        })
        .unwrap_or_default();
    let chosen = match segment {
        Some(index) => *frames.get(index as usize).ok_or_else(|| {
            AppError::unprocessable(
                "invalid_segment",
                format!(
                    "segment {index} does not exist: the capture has {} segment(s), numbered from 0",
                    frames.len()
                ),
            )
        })?,
        None => frames.iter().copied().max().ok_or_else(|| {
            AppError::unprocessable(
                "capture_too_short",
                "the capture has no segment of object motion to synthesize from",
            )
        })?,
    };
    let min = omomo::windows::MIN_SEQUENCE_FRAMES as u64;
    if chosen < min {
        return Err(AppError::unprocessable(
            "capture_too_short",
            format!(
                "the segment has {chosen} frames at 30 fps, fewer than the {min} ({:.1} s) the model needs",
                min as f64 / 30.0
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod fit_tests {
    use super::*;

    #[test]
    fn segments_and_lengths_are_checked_against_the_report() {
        let report = serde_json::json!({"segments": [{"frames": 20}, {"frames": 90}]});
        assert!(check_capture_fits(None, &report).is_ok());
        assert!(check_capture_fits(Some(1), &report).is_ok());
        let short = check_capture_fits(Some(0), &report).unwrap_err();
        assert!(short.to_string().contains("20 frames"), "{short}");
        let missing = check_capture_fits(Some(2), &report).unwrap_err();
        assert!(missing.to_string().contains("segment 2"), "{missing}");
        let empty = check_capture_fits(None, &serde_json::json!({"segments": []})).unwrap_err();
        assert!(empty.to_string().contains("no segment"), "{empty}");
    }
}
