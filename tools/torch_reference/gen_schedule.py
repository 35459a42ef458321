"""Writes omomo/tests/fixtures/parity/schedule.json: the reference cosine
schedule (Nichol & Dhariwal, s = 0.008, 1000 steps, betas clipped to 0.999)
and its derived buffers, computed in float64 with numpy, independently of
both the Rust code and the PyTorch reference.

Run: python tools/torch_reference/gen_schedule.py (numpy only).
Full arrays for betas and alphas_cumprod; every other buffer at a subset of
steps (to keep the fixture small), listed in "indices".
"""

import json
import math
import pathlib

import numpy as np

OUT = pathlib.Path(__file__).resolve().parents[2] / "omomo/tests/fixtures/parity/schedule.json"


def main():
    timesteps, s = 1000, 0.008
    x = np.linspace(0, timesteps, timesteps + 1, dtype=np.float64)
    ac = np.cos(((x / timesteps) + s) / (1 + s) * math.pi * 0.5) ** 2
    ac = ac / ac[0]
    betas = np.clip(1 - ac[1:] / ac[:-1], 0, 0.999)
    alphas = 1.0 - betas
    acp = np.cumprod(alphas)
    acp_prev = np.concatenate([[1.0], acp[:-1]])
    post_var = betas * (1 - acp_prev) / (1 - acp)
    buffers = {
        "alphas_cumprod_prev": acp_prev,
        "sqrt_alphas_cumprod": np.sqrt(acp),
        "sqrt_one_minus_alphas_cumprod": np.sqrt(1 - acp),
        "log_one_minus_alphas_cumprod": np.log(1 - acp),
        "sqrt_recip_alphas_cumprod": np.sqrt(1 / acp),
        "sqrt_recipm1_alphas_cumprod": np.sqrt(1 / acp - 1),
        "posterior_variance": post_var,
        "posterior_log_variance_clipped": np.log(np.maximum(post_var, 1e-20)),
        "posterior_mean_coef1": betas * np.sqrt(acp_prev) / (1 - acp),
        "posterior_mean_coef2": (1 - acp_prev) * np.sqrt(alphas) / (1 - acp),
    }
    indices = sorted(set(range(0, 10)) | set(range(0, 1000, 37)) | set(range(990, 1000)))
    doc = {
        "source": "tools/torch_reference/gen_schedule.py (numpy float64)",
        "timesteps": timesteps,
        "s": s,
        "betas": betas.tolist(),
        "alphas_cumprod": acp.tolist(),
        "indices": indices,
        "subset": {k: v[indices].tolist() for k, v in buffers.items()},
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(doc))
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
