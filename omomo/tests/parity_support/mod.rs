//! Shared helpers of the parity tests: the fixtures written by
//! `tools/torch_reference/gen_parity.py` and the tiny configurations they use.

#![allow(dead_code)]

use std::path::PathBuf;

use burn::prelude::*;
use omomo::denoiser::{BpsMlpConfig, DenoiserConfig};
use omomo::rng::LegacyRandomState;
use serde_json::Value;

/// `omomo/tests/fixtures/parity/<name>`.
pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/parity"
    ))
    .join(name)
}

/// The parsed `parity.json`.
pub fn parity() -> Value {
    let text = std::fs::read_to_string(fixture("parity.json")).expect("parity.json is committed");
    serde_json::from_str(&text).expect("parity.json is valid JSON")
}

fn apply_tiny(config: DenoiserConfig, doc: &Value) -> DenoiserConfig {
    let c = &doc["config"];
    let get = |k: &str| c[k].as_u64().expect("config field") as usize;
    config
        .with_d_model(get("d_model"))
        .with_n_layers(get("n_layers"))
        .with_n_heads(get("n_heads"))
        .with_d_k(get("d_k"))
        .with_d_v(get("d_v"))
        .with_d_ffn(get("d_ffn"))
        .with_max_timesteps(get("max_timesteps"))
        .with_d_step_embedding(get("d_step_embedding"))
        .with_d_step_hidden(get("d_step_hidden"))
}

/// The tiny stage-1 configuration of the fixtures.
pub fn tiny_stage1(doc: &Value) -> DenoiserConfig {
    let bps: Vec<usize> = doc["bps"]
        .as_array()
        .expect("bps widths")
        .iter()
        .map(|v| v.as_u64().expect("width") as usize)
        .collect();
    let bps = BpsMlpConfig::new()
        .with_d_input(bps[0])
        .with_d_hidden(bps[1])
        .with_d_output(bps[2]);
    apply_tiny(DenoiserConfig::new(6).with_bps(Some(bps)), doc)
}

/// The tiny stage-2 configuration of the fixtures.
pub fn tiny_stage2(doc: &Value) -> DenoiserConfig {
    apply_tiny(DenoiserConfig::new(204), doc)
}

/// `(np.random.RandomState(seed).standard_normal(shape) * scale).astype(float32)`
/// from a `[seed, shape, scale]` recipe.
pub fn normal_input(recipe: &Value, device: &Device) -> Tensor<3> {
    let seed = recipe[0].as_u64().expect("seed") as u32;
    let shape: Vec<usize> = recipe[1]
        .as_array()
        .expect("shape")
        .iter()
        .map(|v| v.as_u64().expect("dim") as usize)
        .collect();
    let scale = recipe[2].as_f64().expect("scale");
    let mut rng = LegacyRandomState::seed(seed);
    let n: usize = shape.iter().product();
    let values: Vec<f32> = (0..n)
        .map(|_| (rng.standard_normal() * scale) as f32)
        .collect();
    Tensor::from_data(
        TensorData::new(values, [shape[0], shape[1], shape[2]]),
        device,
    )
}

/// A JSON array of numbers.
pub fn floats(value: &Value) -> Vec<f32> {
    value
        .as_array()
        .expect("array")
        .iter()
        .map(|v| v.as_f64().expect("number") as f32)
        .collect()
}

/// A JSON array of unsigned integers.
pub fn usizes(value: &Value) -> Vec<usize> {
    value
        .as_array()
        .expect("array")
        .iter()
        .map(|v| v.as_u64().expect("integer") as usize)
        .collect()
}

/// 1 for the first `seq_len[b]` frames of row b, 0 after.
pub fn frame_mask(seq_len: &[usize], frames: usize, device: &Device) -> Tensor<2> {
    let values: Vec<f32> = seq_len
        .iter()
        .flat_map(|&len| (0..frames).map(move |t| if t < len { 1.0 } else { 0.0 }))
        .collect();
    Tensor::from_data(TensorData::new(values, [seq_len.len(), frames]), device)
}

/// Largest absolute difference between a tensor and expected values.
pub fn max_abs_diff(got: Tensor<3>, expected: &[f32]) -> f32 {
    let got = got.into_data().try_into_vec::<f32>().expect("f32 tensor");
    assert_eq!(got.len(), expected.len(), "element count");
    got.iter()
        .zip(expected)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max)
}
