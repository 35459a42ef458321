//! Where a bench ran: the CPU model, its SIMD features and the matrix
//! kernel, so tables from different machines are not compared blindly.

/// `cpu: <model>; SIMD: avx2 fma avx512f (those present)`, and `; matmul
/// kernel: <name>` when `kernel` is given.
pub fn machine_line(kernel: Option<omomo::matmul::Kernel>) -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, name)| name.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let mut features: Vec<&str> = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            features.push("avx2");
        }
        if std::arch::is_x86_feature_detected!("fma") {
            features.push("fma");
        }
        if std::arch::is_x86_feature_detected!("avx512f") {
            features.push("avx512f");
        }
    }
    let features = if features.is_empty() {
        "none of avx2, fma, avx512f".to_string()
    } else {
        features.join(" ")
    };
    let mut line = format!("cpu: {model}; SIMD: {features}");
    if let Some(kernel) = kernel {
        line.push_str(&format!(
            "; matmul kernel: {kernel} (OMOMO_MATMUL=avx512|avx2|portable caps it)"
        ));
    }
    line
}
