"""PyTorch CPU timings of the reference-size denoisers, the baseline of
`cargo bench -p omomo --bench denoiser`.

Same shapes as the Rust bench: full reference size (d_model 512, 4 layers,
4 heads x 256, FFN 512), T = 120 frames (+1 step token), stage 2 (204
features, input 408) and stage 1 (6 features, input 265, BPS encoded once).
Forward at B = 1 and B = 8, and one 120-frame window through both stages
with DDIM-50 at B = 1 (50 stage-1 + 50 stage-2 calls). Threads: 2 (the build
machine has 2 cores), `torch.no_grad()`, float32, eval mode.

Writes tools/torch_reference/bench_pytorch.json; run with
/work/venv-torch/bin/python tools/torch_reference/bench.py
"""

import json
import pathlib
import platform
import statistics
import time

import torch

from omomo_reference import CondGaussianDiffusion, RowNoise

OUT = pathlib.Path(__file__).resolve().parent / "bench_pytorch.json"
REFERENCE = dict(
    d_model=512, n_layers=4, n_heads=4, d_k=256, d_v=256, d_ffn=512, max_timesteps=121,
    d_step_embedding=64, d_step_hidden=256,
)


def median_ms(fn, runs, warmup=2):
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times), min(times)


def main():
    torch.set_num_threads(2)
    torch.manual_seed(0)
    frames = 120
    stage1 = CondGaussianDiffusion(6, REFERENCE, bps=(3072, 512, 256)).eval()
    stage2 = CondGaussianDiffusion(204, REFERENCE).eval()
    results = {"torch": torch.__version__, "threads": torch.get_num_threads(),
               "machine": platform.processor() or platform.machine(), "frames": frames}
    with torch.no_grad():
        for b in (1, 8):
            x = torch.randn(b, frames, 204)
            cond = torch.randn(b, frames, 204)
            t = torch.full((b,), 500, dtype=torch.long)
            med, low = median_ms(lambda: stage2.denoise_fn(x, t, cond), runs=20 if b == 1 else 8)
            results[f"stage2_forward_b{b}_ms"] = {"median": med, "min": low}
            x1 = torch.randn(b, frames, 6)
            c1 = stage1.encode_condition(torch.randn(b, frames, 3075))
            med, low = median_ms(lambda: stage1.denoise_fn(x1, t, c1), runs=20 if b == 1 else 8)
            results[f"stage1_forward_b{b}_ms"] = {"median": med, "min": low}

        c1 = torch.randn(1, frames, 3075)
        c2 = torch.randn(1, frames, 204)

        def window():
            stage1.ddim_sample((1, frames, 6), c1, RowNoise([1]), 50, 0.0)
            stage2.ddim_sample((1, frames, 204), c2, RowNoise([2]), 50, 0.0)

        med, low = median_ms(window, runs=3, warmup=1)
        results["window_ddim50_two_stage_ms"] = {"median": med, "min": low}
    OUT.write_text(json.dumps(results, indent=1))
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
