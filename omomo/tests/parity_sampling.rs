//! Sampling parity with the PyTorch reference: full 1000-step DDPM loops and
//! a DDIM loop with η > 0 and inpainting, run with the same per-row noise
//! streams (numpy `RandomState` seeds), must end within 1e-3 of PyTorch.

mod parity_support;

use std::sync::atomic::AtomicBool;

use burn::prelude::*;
use omomo::denoiser::Denoiser;
use omomo::import::import_denoiser;
use omomo::sampler::ddim::ddim_timesteps;
use omomo::sampler::{DdimSampler, DdpmSampler, Inpaint, RowNoise, SampleSpec, Sampler};
use omomo::schedule::Schedule;
use parity_support::*;

const TOLERANCE: f32 = 1e-3;

fn seeds(value: &serde_json::Value) -> Vec<u32> {
    usizes(value).into_iter().map(|s| s as u32).collect()
}

/// Runs `sampler` with `model` on an encoded condition.
fn run(
    sampler: &dyn Sampler,
    model: &Denoiser,
    cond_raw: Tensor<3>,
    d_feats: usize,
    frame_mask: Option<Tensor<2>>,
    inpaint: Option<&Inpaint>,
    noise_seeds: &[u32],
) -> Tensor<3> {
    let device = cond_raw.device();
    let [b, t, _] = cond_raw.dims();
    let schedule = Schedule::reference();
    let cond = model.encode_condition(cond_raw);
    let cancel = AtomicBool::new(false);
    let spec = SampleSpec {
        schedule: &schedule,
        device: &device,
        shape: [b, t, d_feats],
        inpaint,
        cancel: &cancel,
    };
    let mut denoise = |x_t: Tensor<3>, step: usize| {
        let steps =
            Tensor::<1, Int>::from_data(TensorData::new(vec![step as i64; b], [b]), &device);
        model.forward_encoded(x_t, cond.clone(), steps, frame_mask.clone())
    };
    let mut calls = 0;
    let out = sampler
        .sample(
            spec,
            &mut denoise,
            &mut RowNoise::new(noise_seeds),
            &mut |done, steps| {
                calls += 1;
                assert_eq!(done, calls);
                assert_eq!(steps, sampler.steps(&schedule));
            },
        )
        .expect("sampling runs");
    assert_eq!(calls, sampler.steps(&schedule));
    out
}

#[test]
fn stage1_ddpm_1000_steps_matches_pytorch() {
    let doc = parity();
    let device = Device::flex();
    let (model, _) = import_denoiser(&fixture("stage1.pt"), &tiny_stage1(&doc), &device).unwrap();
    let cond = normal_input(&doc["inputs"]["stage1_cond"], &device);
    let out = run(
        &DdpmSampler,
        &model,
        cond,
        6,
        None,
        None,
        &seeds(&doc["stage1_ddpm_seeds"]),
    );
    let diff = max_abs_diff(out, &floats(&doc["stage1_ddpm"]));
    assert!(diff < TOLERANCE, "stage 1 DDPM differs by {diff}");
}

#[test]
fn stage2_ddpm_on_a_padded_window_matches_pytorch() {
    let doc = parity();
    let device = Device::flex();
    let (model, _) = import_denoiser(&fixture("stage2.pt"), &tiny_stage2(&doc), &device).unwrap();
    let frames = doc["stage2_frames"].as_u64().unwrap() as usize;
    let cond = normal_input(&doc["inputs"]["stage2_cond"], &device);
    let [b, _, d] = cond.dims();
    let cond = cond.slice([0..b, 0..frames, 0..d]);
    let mask = frame_mask(&usizes(&doc["stage2_seq_len"]), frames, &device);
    let out = run(
        &DdpmSampler,
        &model,
        cond,
        204,
        Some(mask),
        None,
        &seeds(&doc["stage2_ddpm_seeds"]),
    );
    let diff = max_abs_diff(out, &floats(&doc["stage2_ddpm"]));
    assert!(diff < TOLERANCE, "stage 2 DDPM differs by {diff}");
}

#[test]
fn stage2_ddim_with_eta_and_inpainting_matches_pytorch() {
    let doc = parity();
    let device = Device::flex();
    let (model, _) = import_denoiser(&fixture("stage2.pt"), &tiny_stage2(&doc), &device).unwrap();
    let frames = doc["stage2_frames"].as_u64().unwrap() as usize;
    let cond = normal_input(&doc["inputs"]["stage2_cond"], &device);
    let [b, _, d] = cond.dims();
    let cond = cond.slice([0..b, 0..frames, 0..d]);
    let known = normal_input(&doc["inpaint_known"], &device).clamp(-1.0, 1.0);
    let known_frames = doc["inpaint_frames"].as_u64().unwrap() as usize;
    let mask =
        Tensor::<3>::zeros([b, frames, d], &device).slice_fill([0..b, 0..known_frames, 0..d], 1.0);
    let inpaint = Inpaint {
        known: known.clone(),
        mask,
    };
    let sampler = DdimSampler {
        steps: doc["stage2_ddim_steps"].as_u64().unwrap() as usize,
        eta: doc["stage2_ddim_eta"].as_f64().unwrap(),
    };
    let out = run(
        &sampler,
        &model,
        cond,
        204,
        None,
        Some(&inpaint),
        &seeds(&doc["stage2_ddim_seeds"]),
    );
    let expected = floats(&doc["stage2_ddim"]);
    let diff = max_abs_diff(out.clone(), &expected);
    assert!(diff < TOLERANCE, "stage 2 DDIM differs by {diff}");
    // The known frames come out exactly as given.
    let head = out.slice([0..b, 0..known_frames, 0..d]);
    let known_head = known.slice([0..b, 0..known_frames, 0..d]);
    let gap = (head - known_head).abs().max().into_scalar::<f32>();
    assert_eq!(gap, 0.0);
}

#[test]
fn ddim_step_selection_matches_torch_linspace() {
    let doc = parity();
    for (steps, times) in doc["ddim_times"].as_object().unwrap() {
        let steps: usize = steps.parse().unwrap();
        let times: Vec<i64> = times
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap())
            .collect();
        let pairs = ddim_timesteps(1000, steps);
        let ours: Vec<i64> = pairs
            .iter()
            .map(|&(t, _)| t as i64)
            .chain(std::iter::once(
                pairs.last().unwrap().1.map_or(-1, |t| t as i64),
            ))
            .collect();
        assert_eq!(ours, times, "{steps} steps");
    }
}
