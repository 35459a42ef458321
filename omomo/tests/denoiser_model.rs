//! Behaviour of the denoiser a user relies on: the reference presets have
//! the reference's parameter counts, padding works as in the reference, and
//! a bundle round trip keeps the network bit for bit.

use burn::prelude::*;
use burn::store::ModuleSnapshot;
use omomo::bps::BpsBasis;
use omomo::bundle::{ModelBundle, SamplerDefaults};
use omomo::denoiser::{Denoiser, DenoiserConfig};
use omomo::normalize::JointStats;
use omomo::schedule::Schedule;

fn parameter_count(model: &Denoiser) -> usize {
    model
        .collect(None, None, false)
        .iter()
        .map(|t| t.shape.iter().product::<usize>())
        .sum()
}

fn normal(shape: [usize; 3], seed: u64, device: &Device) -> Tensor<3> {
    // A small LCG keeps the test independent of burn's global RNG.
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let n = shape.iter().product();
    let values: Vec<f32> = (0..n)
        .map(|_| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect();
    Tensor::from_data(TensorData::new(values, shape), device)
}

#[test]
fn reference_presets_have_the_reference_parameter_counts() {
    let device = Device::flex();
    // shared/spec/omomo.md §3: 12,504,582 and 10,974,668 (without the frozen table).
    assert_eq!(
        parameter_count(&DenoiserConfig::reference_stage1().init(&device)),
        12_504_582
    );
    assert_eq!(
        parameter_count(&DenoiserConfig::reference_stage2().init(&device)),
        10_974_668
    );
    assert_eq!(DenoiserConfig::reference_stage1().d_input_feats(), 265);
    assert_eq!(DenoiserConfig::reference_stage2().d_input_feats(), 408);
}

#[test]
fn padded_frames_are_zeroed_but_still_attended_to() {
    let device = Device::flex();
    device.seed(3);
    let config = DenoiserConfig::small_stage2().with_n_layers(1);
    let model = config.init(&device);
    let (b, t, d) = (2, 10, 204);
    let steps = Tensor::<1, Int>::from_data(TensorData::new(vec![5i64, 700], [2]), &device);
    let mask_values: Vec<f32> = (0..b * t)
        .map(|i| if i % t < 6 { 1.0 } else { 0.0 })
        .collect();
    let mask = Tensor::<2>::from_data(TensorData::new(mask_values, [b, t]), &device);
    let x = normal([b, t, d], 1, &device);
    let cond = normal([b, t, d], 2, &device);
    let out = model.forward(x.clone(), cond.clone(), steps.clone(), Some(mask.clone()));

    // Every padded frame of every row comes out as linear_out(0): all equal.
    let padded = out.clone().slice([0..b, 6..t, 0..d]); // [B, 4, D]
    let first = padded.clone().slice([0..1, 0..1, 0..d]);
    let spread = (padded - first).abs().max().into_scalar::<f32>();
    assert_eq!(spread, 0.0);

    // Padded tokens still act as keys and values (no mask in the softmax):
    // changing a padded input changes the real frames' output.
    let x2 = x
        .clone()
        .slice_assign([0..b, 8..9, 0..d], normal([b, 1, d], 9, &device));
    let out2 = model.forward(x2, cond, steps, Some(mask));
    let real = (out.slice([0..b, 0..6, 0..d]) - out2.slice([0..b, 0..6, 0..d]))
        .abs()
        .max()
        .into_scalar::<f32>();
    assert!(
        real > 1e-6,
        "real frames ignored the padded tokens ({real})"
    );
}

#[test]
fn a_saved_bundle_loads_back_identically() {
    let device = Device::flex();
    device.seed(11);
    let stage1_config = DenoiserConfig::small_stage1().with_n_layers(1);
    let stage2_config = DenoiserConfig::small_stage2().with_n_layers(1);
    let mut min = [0f32; 72];
    let mut max = [0f32; 72];
    for i in 0..72 {
        min[i] = -1.0 - i as f32 * 0.01;
        max[i] = 1.0 + i as f32 * 0.02;
    }
    let bundle = ModelBundle {
        id: "test-bundle".to_string(),
        stage1: stage1_config.init(&device),
        stage1_config,
        stage2: stage2_config.init(&device),
        stage2_config,
        stats: JointStats { min, max },
        basis: BpsBasis::reference(),
        sampler: SamplerDefaults::default(),
        window_frames: 120,
        overlap_frames: 30,
        schedule: Schedule::reference(),
        object_placement: glam::Vec2::new(0.0, -0.5),
        canonical_heading: omomo::canon::CanonHeading::Travel,
        packed: Default::default(),
    };
    let dir = std::env::temp_dir().join(format!("omomo-bundle-test-{}", std::process::id()));
    bundle.save(&dir).expect("save");
    assert!(
        !dir.join("bps.json").exists(),
        "the reference basis is stored as a flag"
    );
    let loaded = ModelBundle::load(&dir, &device).expect("load");
    assert_eq!(loaded.id, "test-bundle");
    assert_eq!(loaded.stats, bundle.stats);
    assert_eq!(loaded.basis, bundle.basis);
    assert_eq!(loaded.sampler, bundle.sampler);
    assert_eq!(loaded.object_placement, bundle.object_placement);
    assert_eq!(loaded.canonical_heading, bundle.canonical_heading);
    assert!(loaded.packed().is_some(), "both stages pack for sampling");

    let (b, t) = (1, 12);
    let steps = Tensor::<1, Int>::from_data(TensorData::new(vec![321i64], [1]), &device);
    let x = normal([b, t, 6], 4, &device);
    let cond = normal([b, t, 3075], 5, &device);
    let before = bundle
        .stage1
        .forward(x.clone(), cond.clone(), steps.clone(), None);
    let after = loaded.stage1.forward(x, cond, steps, None);
    assert_eq!(before.into_data(), after.into_data());

    // A bundle whose weights do not fit its config is refused, naming the file.
    let wrong = omomo::bundle::BundleConfigFile {
        stage1: DenoiserConfig::small_stage1().with_n_layers(2),
        ..serde_json::from_str(&std::fs::read_to_string(dir.join("config.json")).unwrap()).unwrap()
    };
    std::fs::write(
        dir.join("config.json"),
        serde_json::to_string(&wrong).unwrap(),
    )
    .unwrap();
    let err = ModelBundle::load(&dir, &device).unwrap_err().to_string();
    assert!(err.contains("stage1.safetensors"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
