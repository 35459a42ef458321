"""Interleaved A/B timing of the denoiser forward: PyTorch CPU and omomo's
packed path take turns, N rounds, on the same machine within seconds of
each other. This VM's speed drifts 2-3x within an hour, so figures from two
separate runs can disagree by more than the difference being measured;
alternating and taking medians over rounds settles it.

    /work/venv-torch/bin/python tools/torch_reference/interleave.py --rounds 5

Each round: PyTorch (2 threads) times the four forwards (stage 1 and 2,
B = 1 and 8), then `cargo bench -p omomo --bench denoiser --profile dev --
--forward-only` times ours. Prints one row per round and the medians of the
per-round ratios (PyTorch / omomo; > 1 means omomo is faster).
"""

import argparse
import pathlib
import re
import statistics
import subprocess

import torch

from bench import REFERENCE, median_ms
from omomo_reference import CondGaussianDiffusion

ROOT = pathlib.Path(__file__).resolve().parents[2]
KEYS = [("stage 1", 1), ("stage 1", 8), ("stage 2", 1), ("stage 2", 8)]
ROW = re.compile(r"^\| (stage [12]) forward B=(\d+), T=\d+ \| ([0-9.]+) ")


def torch_round(stage1, stage2, frames):
    out = {}
    with torch.no_grad():
        for b in (1, 8):
            t = torch.full((b,), 500, dtype=torch.long)
            x = torch.randn(b, frames, 204)
            cond = torch.randn(b, frames, 204)
            runs = 20 if b == 1 else 8
            out[("stage 2", b)] = median_ms(lambda: stage2.denoise_fn(x, t, cond), runs)[0]
            x1 = torch.randn(b, frames, 6)
            c1 = stage1.encode_condition(torch.randn(b, frames, 3075))
            out[("stage 1", b)] = median_ms(lambda: stage1.denoise_fn(x1, t, c1), runs)[0]
    return out


def omomo_round():
    cmd = ["cargo", "bench", "-q", "-p", "omomo", "--bench", "denoiser", "--profile", "dev",
           "--", "--forward-only"]
    text = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    out = {}
    for line in text.splitlines():
        m = ROW.match(line)
        if m:
            out[(m.group(1), int(m.group(2)))] = float(m.group(3))
    missing = [k for k in KEYS if k not in out]
    if missing:
        raise SystemExit(f"bench output lacks {missing}:\n{text}")
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(2)
    torch.manual_seed(0)
    stage1 = CondGaussianDiffusion(6, REFERENCE, bps=(3072, 512, 256)).eval()
    stage2 = CondGaussianDiffusion(204, REFERENCE).eval()
    ratios = {k: [] for k in KEYS}
    header = " | ".join(f"{s} B={b}" for s, b in KEYS)
    print(f"| round | {header} |")
    print("|---" * (len(KEYS) + 1) + "|")
    for r in range(args.rounds):
        theirs = torch_round(stage1, stage2, 120)
        ours = omomo_round()
        cells = []
        for k in KEYS:
            ratios[k].append(theirs[k] / ours[k])
            cells.append(f"{ours[k]:.1f} vs {theirs[k]:.1f} ({theirs[k] / ours[k]:.2f})")
        print(f"| {r + 1} | " + " | ".join(cells) + " |", flush=True)
    med = " | ".join(f"{statistics.median(ratios[k]):.2f}" for k in KEYS)
    print(f"| median ratio | {med} |")
    print("cells: omomo ms vs PyTorch ms (PyTorch / omomo; > 1: omomo faster)")


if __name__ == "__main__":
    main()
