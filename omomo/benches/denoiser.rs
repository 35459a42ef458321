//! Denoiser and sampler timings at the reference size on `Device::flex()`,
//! next to PyTorch CPU (2 threads) from `tools/torch_reference/bench_pytorch.json`.
//!
//! `cargo bench -p omomo --bench denoiser` (release; `--profile dev` works
//! too: dependencies and this crate are optimised there). Prints tables:
//! forward median ms at B = 1 and 8, T = 120, both stages, on the packed
//! sampling path ([`PackedDenoiser`]) and on the burn module, next to
//! PyTorch; one 120-frame window through both stages with DDIM-50; DDPM-1000
//! estimated from the per-call cost; a 60 s capture end to end through
//! `synthesize` with the shipped small model and at full reference size;
//! and a per-operation breakdown of one burn decoder layer (`--
//! --forward-only`: the forward rows alone). Reference-size
//! weights are random: the cost does not depend on them.

use std::hint::black_box;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use burn::prelude::*;
use burn::tensor::activation::softmax;
use capture_format::{ObjectMesh, ObjectTrack, RigidPose, TrackSegment};
use omomo::bundle::ModelBundle;
use omomo::denoiser::{Denoiser, DenoiserConfig, PackedDenoiser};
use omomo::pipeline::{SynthesisOptions, synthesize};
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
    packed: Option<&PackedDenoiser>,
    d_feats: usize,
    d_cond_raw: usize,
    b: usize,
    device: &Device,
) -> (f64, f64) {
    let x = random([b, FRAMES, d_feats], device);
    let cond = model.encode_condition(random([b, FRAMES, d_cond_raw], device));
    let steps = Tensor::<1, Int>::from_data(TensorData::new(vec![500i64; b], [b]), device);
    let runs = if b == 1 { 20 } else { 8 };
    match packed {
        None => time_ms(runs, || {
            let out = model.forward_encoded(x.clone(), cond.clone(), steps.clone(), None);
            black_box(out.into_data());
        }),
        Some(packed) => {
            let cond: Vec<f32> = cond.into_data().try_into_vec().expect("f32");
            time_ms(runs, || {
                let out = packed.forward(x.clone(), &cond, steps.clone(), None);
                black_box(out.into_data());
            })
        }
    }
}

fn window_ddim50_ms(
    stage1: &Denoiser,
    stage2: &Denoiser,
    packed: Option<&[PackedDenoiser; 2]>,
    device: &Device,
) -> (f64, f64) {
    let schedule = Schedule::reference();
    let cancel = AtomicBool::new(false);
    let sampler = DdimSampler::new(50);
    let cond1 = stage1.encode_condition(random([1, FRAMES, 3075], device));
    let cond2 = random([1, FRAMES, 204], device);
    let values = |t: &Tensor<3>| -> Vec<f32> { t.clone().into_data().try_into_vec().expect("f32") };
    let (values1, values2) = (values(&cond1), values(&cond2));
    time_ms(3, || {
        for (k, (model, cond, d)) in [(stage1, &cond1, 6), (stage2, &cond2, 204)]
            .into_iter()
            .enumerate()
        {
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
                match packed {
                    Some(p) => {
                        p[k].forward(x, if k == 0 { &values1 } else { &values2 }, steps, None)
                    }
                    None => model.forward_encoded(x, cond.clone(), steps, None),
                }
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

#[path = "support/bps_scene.rs"]
mod bps_scene;
#[path = "support/machine.rs"]
mod machine;

/// `tools/<name>.json` (written by the Python benches), if present.
fn tools_json(name: &str) -> Option<serde_json::Value> {
    let path = format!("{}/../tools/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// Best of 5: BPS of the shared scene (120 frames, 50k vertices), ms.
fn bps_ms() -> f64 {
    let basis = omomo::bps::BpsBasis::reference();
    let vertices = bps_scene::mesh();
    let poses: Vec<_> = (0..bps_scene::FRAMES).map(bps_scene::pose).collect();
    let encoder = omomo::bps::BpsEncoder::new(&basis, &vertices).expect("encoder");
    (0..5)
        .map(|_| {
            let start = Instant::now();
            black_box(encoder.encode(&poses).expect("encode"));
            start.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

/// The shipped default bundle (`models/default`).
fn shipped_bundle(device: &Device) -> ModelBundle {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/default");
    ModelBundle::load(std::path::Path::new(dir), device).expect("the shipped model loads")
}

/// A 40 × 30 × 30 cm box carried for 60 s around a 3 m loop, turning and
/// bobbing: 1800 frames at 30 fps.
fn sixty_second_capture() -> (ObjectTrack, ObjectMesh) {
    let (hx, hy, hz) = (0.2, 0.15, 0.15);
    let vertices = (0..8)
        .map(|i| {
            glam::Vec3::new(
                if i & 1 == 0 { -hx } else { hx },
                if i & 2 == 0 { -hy } else { hy },
                if i & 4 == 0 { -hz } else { hz },
            )
        })
        .collect();
    let faces = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    let poses = (0..1800)
        .map(|f| {
            let s = f as f64 / 30.0;
            let a = s * std::f64::consts::TAU / 20.0;
            RigidPose::new(
                glam::DQuat::from_rotation_z(a + std::f64::consts::FRAC_PI_2),
                glam::DVec3::new(1.5 * a.cos(), 1.5 * a.sin(), 0.9 + 0.05 * (s * 3.0).sin()),
            )
        })
        .collect();
    (
        ObjectTrack {
            fps: capture_format::SYNTHESIS_FPS,
            segments: vec![TrackSegment {
                start_time_s: 0.0,
                poses,
            }],
        },
        ObjectMesh { vertices, faces },
    )
}

/// Peak resident memory of this process so far (`VmHWM`), MiB.
fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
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

    let packed = [
        PackedDenoiser::new(&stage1, 1e-5).expect("pack stage 1"),
        PackedDenoiser::new(&stage2, 1e-5).expect("pack stage 2"),
    ];
    println!(
        "omomo denoiser bench: full reference size, {} rayon threads",
        rayon::current_num_threads()
    );
    println!("{}", machine::machine_line(Some(omomo::matmul::kernel())));
    println!(
        "| measurement | omomo (packed sampling path) median (min) ms | burn-flex module median (min) ms | reference ms (PyTorch CPU / scipy / numpy) | reference ÷ omomo (> 1: we are faster) |"
    );
    println!("|---|---|---|---|---|");
    let mut per_call = [0.0f64; 2];
    let ratio = |torch: &str, ours: f64| {
        torch
            .parse::<f64>()
            .map_or_else(|_| "-".to_string(), |t| format!("{:.2}", t / ours))
    };
    for (stage, model, d_feats, d_cond, key) in [
        (1, &stage1, 6, 3075, "stage1"),
        (2, &stage2, 204, 204, "stage2"),
    ] {
        for b in [1usize, 8] {
            let (median, min) =
                forward_ms(model, Some(&packed[stage - 1]), d_feats, d_cond, b, &device);
            let (burn_median, burn_min) = forward_ms(model, None, d_feats, d_cond, b, &device);
            if b == 1 {
                per_call[stage - 1] = median;
            }
            let torch = torch_ms(&format!("{key}_forward_b{b}_ms"));
            println!(
                "| stage {stage} forward B={b}, T={FRAMES} | {median:.1} ({min:.1}) | {burn_median:.1} ({burn_min:.1}) | {torch} | {} |",
                ratio(&torch, median)
            );
        }
    }
    if std::env::args().any(|a| a == "--forward-only") {
        // For interleaving with tools/torch_reference/bench.py on a noisy
        // machine: the forward rows only.
        return;
    }
    let (median, min) = window_ddim50_ms(&stage1, &stage2, Some(&packed), &device);
    let (burn_median, burn_min) = window_ddim50_ms(&stage1, &stage2, None, &device);
    let torch_window = torch_ms("window_ddim50_two_stage_ms");
    println!(
        "| one window, both stages, DDIM-50, B=1 | {median:.0} ({min:.0}) | {burn_median:.0} ({burn_min:.0}) | {torch_window} | {} |",
        ratio(&torch_window, median)
    );
    println!(
        "| one window, both stages, DDPM-1000 (estimated: 1000 x per-call) | {:.0} | - | - | - |",
        1000.0 * (per_call[0] + per_call[1])
    );
    let ours = bps_ms();
    let scipy = tools_json("bench_bps.json");
    let scipy_ms = |key: &str| scipy.as_ref().and_then(|s| s[key].as_f64());
    let fmt = |v: Option<f64>| v.map_or_else(|| "n/a".to_string(), |v| format!("{v:.1}"));
    println!(
        "| BPS, 120 frames, 50k-vertex mesh (vs scipy cKDTree, a tree per frame) | {ours:.1} | - | {} | {} |",
        fmt(scipy_ms("ckdtree_per_frame_ms")),
        scipy_ms("ckdtree_per_frame_ms").map_or("-".into(), |t| format!("{:.2}", t / ours))
    );
    println!(
        "| same, vs cKDTree on the rest mesh with rotated queries (our method) | {ours:.1} | - | {} | {} |",
        fmt(scipy_ms("ckdtree_one_tree_ms")),
        scipy_ms("ckdtree_one_tree_ms").map_or("-".into(), |t| format!("{:.2}", t / ours))
    );
    println!(
        "| same, vs numpy brute force (120 × its per-frame time) | {ours:.1} | - | {} | {} |",
        fmt(scipy_ms("numpy_brute_force_ms_per_frame").map(|v| v * 120.0)),
        scipy_ms("numpy_brute_force_ms_per_frame")
            .map_or("-".into(), |t| format!("{:.0}", t * 120.0 / ours))
    );
    let shipped = shipped_bundle(&device);
    for (name, bundle) in [
        (
            "small default model (shipped weights)",
            shipped_bundle(&device),
        ),
        (
            "full reference size (random weights)",
            ModelBundle {
                stage1_config: DenoiserConfig::reference_stage1(),
                stage1: stage1.clone(),
                stage2_config: DenoiserConfig::reference_stage2(),
                stage2: stage2.clone(),
                packed: Default::default(),
                ..shipped
            },
        ),
    ] {
        let options = SynthesisOptions {
            sampler: bundle.sampler.kind,
            ..SynthesisOptions::default()
        };
        let (track, mesh) = sixty_second_capture();
        let start = Instant::now();
        let motions = synthesize(
            &bundle,
            &device,
            &track,
            &mesh,
            &options,
            &mut |_| {},
            &AtomicBool::new(false),
        )
        .expect("synthesis runs");
        let wall = start.elapsed().as_secs_f64();
        black_box(motions);
        println!(
            "| 60 s capture (1800 frames, 20 windows) end to end, {name}, {:?}: {:.1}× real time, peak RSS {:.0} MiB | {:.0} | - | - | - |",
            options.sampler,
            60.0 / wall,
            peak_rss_mib(),
            wall * 1e3
        );
    }
    if let Some(t) = &torch {
        println!("(PyTorch: torch {}, {} threads", t["torch"], t["threads"]);
    }
    if let Some(s) = &scipy {
        println!(
            " scipy {}, numpy {}, workers = all cores)",
            s["scipy"], s["numpy"]
        );
    }

    println!();
    println!("| one decoder layer, B=1, 121 tokens | median ms |");
    println!("|---|---|");
    for (name, ms) in layer_breakdown(&device) {
        println!("| {name} | {ms:.2} |");
    }
}
