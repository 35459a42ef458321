//! The packed sampling forward matches PyTorch on every matrix kernel this
//! CPU runs (AVX-512, AVX2 + FMA, portable `gemm`), not only the one it
//! picks by default. The kernel is forced process-wide
//! (`matmul::force_kernel`), so this binary holds this one test alone.

mod parity_support;

use burn::prelude::*;
use omomo::denoiser::PackedDenoiser;
use omomo::import::import_denoiser;
use omomo::matmul::{Kernel, force_kernel};
use parity_support::*;

const TOLERANCE: f32 = 1e-4;

#[test]
fn the_packed_forward_matches_pytorch_on_every_supported_kernel() {
    let doc = parity();
    let device = Device::flex();
    let steps: Vec<i64> = usizes(&doc["steps"])
        .into_iter()
        .map(|s| s as i64)
        .collect();
    let steps = Tensor::<1, Int>::from_data(TensorData::new(steps, [2]), &device);
    let kernels = Kernel::supported_kernels();
    for (stage, file, config, frames_key, seq_key) in [
        (1, "stage1.pt", tiny_stage1(&doc), "frames", "seq_len"),
        (2, "stage2.pt", tiny_stage2(&doc), "frames2", "seq_len2"),
    ] {
        let (model, _) = import_denoiser(&fixture(file), &config, &device).expect("import");
        let x = normal_input(&doc["inputs"][format!("stage{stage}_x")], &device);
        let cond_raw = normal_input(&doc["inputs"][format!("stage{stage}_cond")], &device);
        let cond: Vec<f32> = model
            .encode_condition(cond_raw)
            .into_data()
            .try_into_vec()
            .expect("f32");
        let frames = doc[frames_key].as_u64().unwrap() as usize;
        let mask: Vec<f32> = frame_mask(&usizes(&doc[seq_key]), frames, &device)
            .into_data()
            .try_into_vec()
            .expect("f32");
        for &kernel in &kernels {
            assert!(force_kernel(Some(kernel)), "{kernel} is supported");
            // Packed under the forced kernel, weights and attention alike.
            let packed = PackedDenoiser::new(&model, 1e-5).expect("pack");
            for (masked, key) in [
                (false, format!("stage{stage}_forward")),
                (true, format!("stage{stage}_forward_masked")),
            ] {
                let mask = masked.then_some(mask.as_slice());
                let out = packed.forward(x.clone(), &cond, steps.clone(), mask);
                let diff = max_abs_diff(out, &floats(&doc[key.as_str()]));
                assert!(
                    diff < TOLERANCE,
                    "stage {stage} {kernel} (masked {masked}) differs by {diff}"
                );
            }
        }
    }
    assert!(force_kernel(None));
}
