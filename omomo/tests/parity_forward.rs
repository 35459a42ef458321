//! Forward parity with the PyTorch reference: the tiny reference checkpoints
//! (saved like the release's) are imported and the denoisers must reproduce
//! PyTorch's outputs to 1e-4, with and without a padding mask.

mod parity_support;

use burn::prelude::*;
use omomo::denoiser::PackedDenoiser;
use omomo::import::import_denoiser;
use parity_support::*;

const TOLERANCE: f32 = 1e-4;

/// The packed sampling forward on the same inputs (condition encoded by the
/// burn module, as the pipeline does).
fn packed_forward(
    model: &omomo::denoiser::Denoiser,
    x: Tensor<3>,
    cond_raw: Tensor<3>,
    steps: Tensor<1, Int>,
    mask: Option<Tensor<2>>,
) -> Tensor<3> {
    let packed = PackedDenoiser::new(model, 1e-5).expect("pack");
    let cond: Vec<f32> = model
        .encode_condition(cond_raw)
        .into_data()
        .try_into_vec()
        .expect("f32");
    let mask: Option<Vec<f32>> = mask.map(|m| m.into_data().try_into_vec().expect("f32"));
    packed.forward(x, &cond, steps, mask.as_deref())
}

fn steps(doc: &serde_json::Value, device: &Device) -> Tensor<1, Int> {
    let steps: Vec<i64> = usizes(&doc["steps"])
        .into_iter()
        .map(|s| s as i64)
        .collect();
    Tensor::from_data(TensorData::new(steps, [2]), device)
}

#[test]
fn stage1_matches_pytorch_with_and_without_padding() {
    let doc = parity();
    let device = Device::flex();
    let (model, report) =
        import_denoiser(&fixture("stage1.pt"), &tiny_stage1(&doc), &device).expect("import");
    assert_eq!(report.prefix, "ema.ema_model.");
    assert!(
        report
            .checked
            .iter()
            .any(|k| k.ends_with("position_vec.weight"))
    );
    assert!(report.checked.iter().any(|k| k.ends_with(".betas")));
    let x = normal_input(&doc["inputs"]["stage1_x"], &device);
    let cond = normal_input(&doc["inputs"]["stage1_cond"], &device);
    let frames = doc["frames"].as_u64().unwrap() as usize;

    let out = model.forward(x.clone(), cond.clone(), steps(&doc, &device), None);
    let diff = max_abs_diff(out, &floats(&doc["stage1_forward"]));
    assert!(diff < TOLERANCE, "stage 1 forward differs by {diff}");

    let mask = frame_mask(&usizes(&doc["seq_len"]), frames, &device);
    let out = model.forward(
        x.clone(),
        cond.clone(),
        steps(&doc, &device),
        Some(mask.clone()),
    );
    let diff = max_abs_diff(out, &floats(&doc["stage1_forward_masked"]));
    assert!(diff < TOLERANCE, "stage 1 masked forward differs by {diff}");

    // The packed kernels used for sampling give PyTorch's outputs too.
    let out = packed_forward(&model, x.clone(), cond.clone(), steps(&doc, &device), None);
    let diff = max_abs_diff(out, &floats(&doc["stage1_forward"]));
    assert!(diff < TOLERANCE, "stage 1 packed forward differs by {diff}");
    let out = packed_forward(&model, x, cond, steps(&doc, &device), Some(mask));
    let diff = max_abs_diff(out, &floats(&doc["stage1_forward_masked"]));
    assert!(
        diff < TOLERANCE,
        "stage 1 packed masked forward differs by {diff}"
    );
}

#[test]
fn stage2_matches_pytorch_with_and_without_padding() {
    let doc = parity();
    let device = Device::flex();
    let (model, report) =
        import_denoiser(&fixture("stage2.pt"), &tiny_stage2(&doc), &device).expect("import");
    assert_eq!(report.prefix, "ema.ema_model.");
    let x = normal_input(&doc["inputs"]["stage2_x"], &device);
    let cond = normal_input(&doc["inputs"]["stage2_cond"], &device);
    let frames = doc["frames2"].as_u64().unwrap() as usize;

    let out = model.forward(x.clone(), cond.clone(), steps(&doc, &device), None);
    let diff = max_abs_diff(out, &floats(&doc["stage2_forward"]));
    assert!(diff < TOLERANCE, "stage 2 forward differs by {diff}");

    let mask = frame_mask(&usizes(&doc["seq_len2"]), frames, &device);
    let out = model.forward(
        x.clone(),
        cond.clone(),
        steps(&doc, &device),
        Some(mask.clone()),
    );
    let diff = max_abs_diff(out, &floats(&doc["stage2_forward_masked"]));
    assert!(diff < TOLERANCE, "stage 2 masked forward differs by {diff}");

    // The packed kernels used for sampling give PyTorch's outputs too.
    let out = packed_forward(&model, x.clone(), cond.clone(), steps(&doc, &device), None);
    let diff = max_abs_diff(out, &floats(&doc["stage2_forward"]));
    assert!(diff < TOLERANCE, "stage 2 packed forward differs by {diff}");
    let out = packed_forward(&model, x, cond, steps(&doc, &device), Some(mask));
    let diff = max_abs_diff(out, &floats(&doc["stage2_forward_masked"]));
    assert!(
        diff < TOLERANCE,
        "stage 2 packed masked forward differs by {diff}"
    );
}

#[test]
fn a_checkpoint_without_ema_falls_back_to_the_online_weights() {
    let doc = parity();
    let device = Device::flex();
    let (model, report) = import_denoiser(
        &fixture("stage1_model_only.pt"),
        &tiny_stage1(&doc),
        &device,
    )
    .expect("import");
    assert_eq!(report.prefix, "model.");
    let x = normal_input(&doc["inputs"]["stage1_x"], &device);
    let cond = normal_input(&doc["inputs"]["stage1_cond"], &device);
    let out = model.forward(x, cond, steps(&doc, &device), None);
    let diff = max_abs_diff(out.clone(), &floats(&doc["stage1_online_forward"]));
    assert!(diff < TOLERANCE, "online weights differ by {diff}");
    // The EMA and the online weights really differ, so the prefix matters.
    assert!(max_abs_diff(out, &floats(&doc["stage1_forward"])) > 1e-2);
}

#[test]
fn a_checkpoint_for_another_architecture_is_refused_with_the_key() {
    let doc = parity();
    let device = Device::flex();
    let wrong = tiny_stage2(&doc).with_d_model(48);
    let err = import_denoiser(&fixture("stage2.pt"), &wrong, &device).unwrap_err();
    let message = err.to_string();
    assert!(message.contains("shape"), "{message}");
    // Stage-1 weights into a stage-2 network: an unexpected bps_encoder key.
    let err = import_denoiser(&fixture("stage1.pt"), &tiny_stage2(&doc), &device).unwrap_err();
    assert!(err.to_string().contains("bps_encoder") || err.to_string().contains("shape"));
}
