//! The cosine schedule against numpy (`tools/torch_reference/gen_schedule.py`).

use omomo::schedule::Schedule;
use serde_json::Value;

fn fixture() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/parity/schedule.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).expect("committed fixture")).expect("json")
}

fn assert_close(name: &str, ours: &[f64], theirs: &[f64]) {
    assert_eq!(ours.len(), theirs.len(), "{name}: length");
    for (t, (a, b)) in ours.iter().zip(theirs).enumerate() {
        let tolerance = 1e-12 * b.abs().max(1.0);
        assert!((a - b).abs() <= tolerance, "{name}[{t}]: {a} vs numpy {b}");
    }
}

fn values(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn cosine_schedule_matches_numpy_float64() {
    let doc = fixture();
    let schedule = Schedule::reference();
    assert_eq!(
        schedule.steps(),
        doc["timesteps"].as_u64().unwrap() as usize
    );
    assert_close("betas", &schedule.betas, &values(&doc["betas"]));
    assert_close(
        "alphas_cumprod",
        &schedule.alphas_cumprod,
        &values(&doc["alphas_cumprod"]),
    );
    let indices: Vec<usize> = doc["indices"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    let ours: std::collections::HashMap<&str, &[f64]> =
        schedule.named_buffers().into_iter().collect();
    let subset = doc["subset"].as_object().unwrap();
    assert_eq!(subset.len(), 10);
    for (name, theirs) in subset {
        let buffer = ours[name.as_str()];
        let picked: Vec<f64> = indices.iter().map(|&t| buffer[t]).collect();
        assert_close(name, &picked, &values(theirs));
    }
}
