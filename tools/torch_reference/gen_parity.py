"""Writes the parity fixtures of omomo (omomo/tests/fixtures/parity/):

- stage1.pt, stage2.pt: tiny reference models (omomo_reference.py) saved
  exactly like the release's trainer checkpoints,
  `{'step', 'model': state_dict, 'ema': EMA state_dict, 'scaler'}`, the EMA
  state being ema-pytorch 0.0.10's (`initted`, `step`, `online_model.*`,
  `ema_model.*`). The EMA weights differ from the online ones, so a loader
  that picks the wrong copy fails the tests.
- stage1_model_only.pt: `{'model': state_dict}` only (the import fallback).
- parity.json: the tiny configs, the input recipes (numpy RandomState seeds,
  regenerated on the Rust side by omomo::rng), and the outputs of
  forward passes and sampling loops.

Run: /work/venv-torch/bin/python tools/torch_reference/gen_parity.py
(torch CPU, numpy). Deterministic: torch.manual_seed(0).
"""

import copy
import json
import pathlib

import numpy as np
import torch
from torch import nn

from omomo_reference import CondGaussianDiffusion, RowNoise

OUT = pathlib.Path(__file__).resolve().parents[2] / "omomo/tests/fixtures/parity"

TINY = dict(
    d_model=32, n_layers=2, n_heads=2, d_k=16, d_v=16, d_ffn=32, max_timesteps=121,
    d_step_embedding=32, d_step_hidden=64,
)
BPS = (192, 16, 16)  # 64 basis points x 3 -> 16 -> 16
FRAMES = 40  # stage 1
FRAMES2 = 16  # stage 2 forward
STEPS = [17, 803]
SEQ_LEN = [FRAMES, 29]  # row 1 is padded after 29 frames
SEQ_LEN2 = [FRAMES2, 11]


class EMA(nn.Module):
    """The state_dict layout of ema-pytorch 0.0.10's EMA."""

    def __init__(self, model):
        super().__init__()
        self.online_model = model
        self.ema_model = copy.deepcopy(model)
        self.register_buffer("initted", torch.Tensor([True]))
        self.register_buffer("step", torch.tensor([0]))


def randomise_layer_norms(model, gen):
    for m in model.modules():
        if isinstance(m, nn.LayerNorm):
            with torch.no_grad():
                m.weight.copy_(1 + 0.2 * torch.randn(m.weight.shape, generator=gen))
                m.bias.copy_(0.1 * torch.randn(m.bias.shape, generator=gen))


def perturb(model, gen):
    with torch.no_grad():
        for p in model.parameters():
            if p.requires_grad:  # the frozen position table never changes
                p.add_(0.05 * torch.randn(p.shape, generator=gen))


def normal(seed, shape, scale=1.0):
    return torch.from_numpy((np.random.RandomState(seed).standard_normal(shape) * scale).astype(np.float32))


def padding_mask(seq_len, frames):
    tokens = torch.arange(frames + 1)[None, :].expand(len(seq_len), frames + 1)
    return (tokens < torch.tensor(seq_len)[:, None] + 1)[:, None, :]


def flat(t):
    return [float(f"{v:.8g}") for v in t.detach().reshape(-1).tolist()]


def save_checkpoint(path, online, ema):
    ema.step.fill_(1234)
    ckpt = {"step": 1234, "model": online.state_dict(), "ema": ema.state_dict(),
            "scaler": {"scale": 65536.0, "growth_factor": 2.0, "backoff_factor": 0.5,
                       "growth_interval": 2000, "_growth_tracker": 17}}
    torch.save(ckpt, path)


def build(d_feats, bps, gen):
    online = CondGaussianDiffusion(d_feats, TINY, bps=bps)
    randomise_layer_norms(online, gen)
    ema = EMA(online)
    perturb(ema.online_model, gen)  # online != ema from here on
    return online, ema


def main():
    torch.manual_seed(0)
    torch.set_num_threads(1)
    gen = torch.Generator().manual_seed(1)
    OUT.mkdir(parents=True, exist_ok=True)
    doc = {"config": TINY, "bps": list(BPS), "frames": FRAMES, "steps": STEPS, "seq_len": SEQ_LEN,
           "frames2": FRAMES2, "seq_len2": SEQ_LEN2}

    s1_online, s1_ema = build(6, BPS, gen)
    s2_online, s2_ema = build(204, None, gen)
    save_checkpoint(OUT / "stage1.pt", s1_online, s1_ema)
    save_checkpoint(OUT / "stage2.pt", s2_online, s2_ema)
    torch.save({"step": 1234, "model": s1_online.state_dict()}, OUT / "stage1_model_only.pt")
    s1, s2 = s1_ema.ema_model.eval(), s2_ema.ema_model.eval()
    s1_online.eval()

    b, t, t2 = 2, FRAMES, FRAMES2
    mask = padding_mask(SEQ_LEN, t)
    mask2 = padding_mask(SEQ_LEN2, t2)
    steps = torch.tensor(STEPS)
    inputs = {"stage1_x": [100, [b, t, 6], 1.0], "stage1_cond": [101, [b, t, 3 + BPS[0]], 0.3],
              "stage2_x": [102, [b, t2, 204], 1.0], "stage2_cond": [103, [b, t2, 204], 1.0]}
    doc["inputs"] = inputs
    x1, c1 = normal(*inputs["stage1_x"]), normal(*inputs["stage1_cond"])
    x2, c2 = normal(*inputs["stage2_x"]), normal(*inputs["stage2_cond"])
    with torch.no_grad():
        doc["stage1_forward"] = flat(s1.denoise_fn(x1, steps, s1.encode_condition(c1)))
        doc["stage1_forward_masked"] = flat(s1.denoise_fn(x1, steps, s1.encode_condition(c1), mask))
        doc["stage1_online_forward"] = flat(
            s1_online.denoise_fn(x1, steps, s1_online.encode_condition(c1)))
        doc["stage2_forward"] = flat(s2.denoise_fn(x2, steps, c2))
        doc["stage2_forward_masked"] = flat(s2.denoise_fn(x2, steps, c2, mask2))

    # Sampling. Stage 1: the reference DDPM, all 1000 steps.
    seeds = [11, 12]
    doc["stage1_ddpm_seeds"] = seeds
    doc["stage1_ddpm"] = flat(s1.p_sample_loop((b, t, 6), c1, RowNoise(seeds)))
    # Stage 2: DDPM on a shorter, padded window; DDIM-50 with eta and inpainting.
    t2 = 12
    doc["stage2_frames"] = t2
    doc["stage2_seq_len"] = [t2, 9]
    c2s = c2[:, :t2]
    mask2 = padding_mask(doc["stage2_seq_len"], t2)
    doc["stage2_ddpm_seeds"] = [21, 22]
    doc["stage2_ddpm"] = flat(s2.p_sample_loop((b, t2, 204), c2s, RowNoise([21, 22]), mask2))
    known = normal(104, [b, t2, 204], 0.5).clamp(-1, 1)
    inpaint_mask = torch.zeros(b, t2, 204)
    inpaint_mask[:, :4] = 1.0
    doc["inpaint_known"] = [104, [b, t2, 204], 0.5]
    doc["inpaint_frames"] = 4
    doc["stage2_ddim_seeds"] = [31, 32]
    doc["stage2_ddim_steps"] = 50
    doc["stage2_ddim_eta"] = 0.5
    doc["stage2_ddim"] = flat(s2.ddim_sample((b, t2, 204), c2s, RowNoise([31, 32]), 50, 0.5,
                                             inpaint=(known, inpaint_mask)))
    doc["ddim_times"] = {
        str(n): list(reversed(torch.linspace(-1, 999, steps=n + 1).int().tolist()))
        for n in [1, 7, 50, 333, 1000]
    }
    (OUT / "parity.json").write_text(json.dumps(doc))
    for f in sorted(OUT.iterdir()):
        print(f"{f.name}: {f.stat().st_size} bytes")


if __name__ == "__main__":
    main()
