//! Denoiser and sampler timings at the reference size on `Device::flex()`,
//! next to PyTorch CPU (2 threads) from `tools/torch_reference/bench_pytorch.json`.
//!
//! `cargo bench -p omomo --bench denoiser` (release). Prints a table:
//! forward median ms at B = 1 and 8, T = 120, both stages; one 120-frame
//! window through both stages with DDIM-50; DDPM-1000 estimated from the
//! per-call cost; and a per-operation breakdown of one decoder layer.
//! Weights are random: the cost does not depend on them.

use std::hint::black_box;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use burn::prelude::*;
use burn::tensor::activation::softmax;
use omomo::denoiser::{Denoiser, DenoiserConfig};
use omomo::sampler::{DdimSampler, RowNoise, SampleSpec, Sampler};
use omomo::schedule::Schedule;

const FRAMES: usize = 120;

/// Median and minimum wall time of `f` in ms.
fn time_ms(runs: usize, mut f: impl FnMut()) -> (f64, f64) {
    f(); // warm-up (lazy parameter init, allocator)
    let mut times: Vec<f64> = (0..runs)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (times[runs / 2], times[0])
}

fn random(shape: [usize; 3], device: &Device) -> Tensor<3> {
    Tensor::random(shape, burn::tensor::Distribution::Normal(0.0, 1.0), device)
}

fn forward_ms(
    model: &Denoiser,
    d_feats: usize,
    d_cond_raw: usize,
    b: usize,
    device: &Device,
) -> (f64, f64) {
    let x = random([b, FRAMES, d_feats], device);
    let cond = model.encode_condition(random([b, FRAMES, d_cond_raw], device));
    let steps = Tensor::<1, Int>::from_data(TensorData::new(vec![500i64; b], [b]), device);
    let runs = if b == 1 { 20 } else { 8 };
    time_ms(runs, || {
        let out = model.forward_encoded(x.clone(), cond.clone(), steps.clone(), None);
        black_box(out.into_data());
    })
}

fn window_ddim50_ms(stage1: &Denoiser, stage2: &Denoiser, device: &Device) -> (f64, f64) {
    let schedule = Schedule::reference();
    let cancel = AtomicBool::new(false);
    let sampler = DdimSampler::new(50);
    let cond1 = stage1.encode_condition(random([1, FRAMES, 3075], device));
    let cond2 = random([1, FRAMES, 204], device);
    time_ms(3, || {
        for (model, cond, d) in [(stage1, &cond1, 6), (stage2, &cond2, 204)] {
            let spec = SampleSpec {
                schedule: &schedule,
                device,
                shape: [1, FRAMES, d],
                inpaint: None,
                cancel: &cancel,
            };
            let mut denoise = |x: Tensor<3>, t: usize| {
                let steps =
                    Tensor::<1, Int>::from_data(TensorData::new(vec![t as i64], [1]), device);
                model.forward_encoded(x, cond.clone(), steps, None)
            };
            let out = sampler
                .sample(spec, &mut denoise, &mut RowNoise::new(&[1]), &mut |_, _| {})
                .expect("sampling runs");
            black_box(out.into_data());
        }
    })
}

/// One decoder layer's operations at B = 1, T + 1 = 121, D = 512, 4 × 256 heads.
fn layer_breakdown(device: &Device) -> Vec<(String, f64)> {
    let (b, n, d, h, dk) = (1, FRAMES + 1, 512, 4, 256);
    let x = random([b, n, d], device);
    let linear = burn::nn::LinearConfig::new(d, h * dk).init(device);
    let fused = burn::nn::LinearConfig::new(d, 3 * h * dk).init(device);
    let fc = burn::nn::LinearConfig::new(h * dk, d).init(device);
    let ffn = burn::nn::LinearConfig::new(d, d).init(device);
    let norm = burn::nn::LayerNormConfig::new(d).init(device);
    let q = Tensor::<4>::random(
        [b, h, n, dk],
        burn::tensor::Distribution::Normal(0.0, 1.0),
        device,
    );
    let scores = Tensor::<4>::random(
        [b, h, n, n],
        burn::tensor::Distribution::Normal(0.0, 1.0),
        device,
    );
    let heads = random([b, n, h * dk], device);
    let runs = 30;
    let mut rows = Vec::new();
    let mut add =
        |name: &str, f: &mut dyn FnMut()| rows.push((name.to_string(), time_ms(runs, f).0));
    add("q/k/v: 3 x Linear 512->1024", &mut || {
        for _ in 0..3 {
            black_box(linear.forward(x.clone()).into_data());
        }
    });
    add("q/k/v fused: Linear 512->3072", &mut || {
        black_box(fused.forward(x.clone()).into_data());
    });
    add("split heads (reshape+swap, 3x)", &mut || {
        for _ in 0..3 {
            black_box(
                heads
                    .clone()
                    .reshape([b, n, h, dk])
                    .swap_dims(1, 2)
                    .into_data(),
            );
        }
    });
    add("QK^T + AV matmuls", &mut || {
        let s = q.clone().matmul(q.clone().swap_dims(2, 3));
        black_box(s.into_data());
        black_box(scores.clone().matmul(q.clone()).into_data());
    });
    add("softmax [1,4,121,121]", &mut || {
        black_box(softmax(scores.clone(), 3).into_data());
    });
    add("fc: Linear 1024->512", &mut || {
        black_box(fc.forward(heads.clone()).into_data());
    });
    add("FFN: 2 x Linear 512->512 + ReLU", &mut || {
        black_box(
            ffn.forward(burn::tensor::activation::relu(ffn.forward(x.clone())))
                .into_data(),
        );
    });
    add("2 x (residual add + LayerNorm)", &mut || {
        for _ in 0..2 {
            black_box(norm.forward(x.clone() + x.clone()).into_data());
        }
    });
    rows
}

/// `bench_pytorch.json` written by `tools/torch_reference/bench.py`, if present.
fn pytorch_baseline() -> Option<serde_json::Value> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tools/torch_reference/bench_pytorch.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

fn main() {
    let device = Device::flex();
    device.seed(0);
    let stage1 = DenoiserConfig::reference_stage1().init(&device);
    let stage2 = DenoiserConfig::reference_stage2().init(&device);
    let torch = pytorch_baseline();
    let torch_ms = |key: &str| {
        torch
            .as_ref()
            .and_then(|t| t[key]["median"].as_f64())
            .map_or_else(|| "n/a".to_string(), |v| format!("{v:.1}"))
    };

    println!(
        "omomo denoiser bench: burn flex, {} rayon threads",
        rayon::current_num_threads()
    );
    println!("| measurement | burn flex median (min) ms | PyTorch CPU median ms |");
    println!("|---|---|---|");
    let mut per_call = [0.0f64; 2];
    for (stage, model, d_feats, d_cond, key) in [
        (1, &stage1, 6, 3075, "stage1"),
        (2, &stage2, 204, 204, "stage2"),
    ] {
        for b in [1usize, 8] {
            let (median, min) = forward_ms(model, d_feats, d_cond, b, &device);
            if b == 1 {
                per_call[stage - 1] = median;
            }
            println!(
                "| stage {stage} forward B={b}, T={FRAMES} | {median:.1} ({min:.1}) | {} |",
                torch_ms(&format!("{key}_forward_b{b}_ms"))
            );
        }
    }
    let (median, min) = window_ddim50_ms(&stage1, &stage2, &device);
    println!(
        "| one window, both stages, DDIM-50, B=1 | {median:.0} ({min:.0}) | {} |",
        torch_ms("window_ddim50_two_stage_ms")
    );
    println!(
        "| one window, both stages, DDPM-1000 (estimated: 1000 x per-call) | {:.0} | - |",
        1000.0 * (per_call[0] + per_call[1])
    );
    if let Some(t) = &torch {
        println!("(PyTorch: torch {}, {} threads)", t["torch"], t["threads"]);
    }
    println!();
    println!("| one decoder layer, B=1, 121 tokens | median ms |");
    println!("|---|---|");
    for (name, ms) in layer_breakdown(&device) {
        println!("| {name} | {ms:.2} |");
    }
}
