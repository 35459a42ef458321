"""PyTorch reference of the OMOMO denoisers and diffusion, written from the
fact sheet (`shared/spec/omomo.md` sections 2-4 and 8), not copied from the
release.

Module and attribute names follow the release so that `state_dict()` keys are
the release's keys (`bps_encoder.0.weight`,
`denoise_fn.motion_transformer.layer_stack.0.self_attn.w_q.weight`, ...):

- `CondGaussianDiffusion` holds `denoise_fn` (a `TransformerDiffusionModel`),
  the optional `bps_encoder` (stage 1) and the schedule buffers;
- `TransformerDiffusionModel` holds `motion_transformer` (a `Decoder`),
  `linear_out` and `time_mlp`;
- the decoder is post-LN, full attention, the padding mask multiplies each
  sublayer's output instead of entering the softmax.

Only what the Rust parity tests need: forward, DDPM ancestral sampling
(`p_sample_loop`), DDIM. Noise is drawn with numpy's legacy `RandomState`
(one stream per batch row) instead of `torch.randn`, so the Rust sampler can
reproduce a run from the seeds alone (`omomo::sampler::RowNoise`).
"""

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


def sinusoid_table(n_position, d_hid):
    """`get_sinusoid_encoding_table(n, d, padding_idx=0)`."""
    pos = np.arange(n_position, dtype=np.float64)[:, None]
    idx = np.arange(d_hid)[None, :]
    table = pos / np.power(10000, 2 * (idx // 2) / d_hid)
    table[:, 0::2] = np.sin(table[:, 0::2])
    table[:, 1::2] = np.cos(table[:, 1::2])
    table[0] = 0.0
    return torch.FloatTensor(table)


class SinusoidalPosEmb(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.dim = dim

    def forward(self, x):
        half_dim = self.dim // 2
        emb = math.log(10000) / (half_dim - 1)
        emb = torch.exp(torch.arange(half_dim, device=x.device) * -emb)
        emb = x[:, None] * emb[None, :]
        return torch.cat((emb.sin(), emb.cos()), dim=-1)


class MultiHeadAttention(nn.Module):
    def __init__(self, n_head, d_model, d_k, d_v, dropout=0.1):
        super().__init__()
        self.n_head, self.d_k, self.d_v = n_head, d_k, d_v
        self.w_q = nn.Linear(d_model, n_head * d_k)
        self.w_k = nn.Linear(d_model, n_head * d_k)
        self.w_v = nn.Linear(d_model, n_head * d_v)
        nn.init.normal_(self.w_q.weight, mean=0, std=np.sqrt(2.0 / (d_model + d_k)))
        nn.init.normal_(self.w_k.weight, mean=0, std=np.sqrt(2.0 / (d_model + d_k)))
        nn.init.normal_(self.w_v.weight, mean=0, std=np.sqrt(2.0 / (d_model + d_v)))
        self.fc = nn.Linear(n_head * d_v, d_model)
        nn.init.xavier_normal_(self.fc.weight)
        self.layer_norm = nn.LayerNorm(d_model)
        self.attn_dropout = nn.Dropout(dropout)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x):
        b, n, _ = x.shape
        h, d_k, d_v = self.n_head, self.d_k, self.d_v
        q = self.w_q(x).view(b, n, h, d_k).permute(2, 0, 1, 3).reshape(h * b, n, d_k)
        k = self.w_k(x).view(b, n, h, d_k).permute(2, 0, 1, 3).reshape(h * b, n, d_k)
        v = self.w_v(x).view(b, n, h, d_v).permute(2, 0, 1, 3).reshape(h * b, n, d_v)
        attn = torch.bmm(q, k.transpose(1, 2)) / np.power(d_k, 0.5)
        attn = self.attn_dropout(F.softmax(attn, dim=2))
        out = torch.bmm(attn, v).view(h, b, n, d_v).permute(1, 2, 0, 3).reshape(b, n, h * d_v)
        out = self.dropout(self.fc(out))
        return self.layer_norm(out + x)


class PositionwiseFeedForward(nn.Module):
    def __init__(self, d_in, d_hid, dropout=0.1):
        super().__init__()
        self.w_1 = nn.Conv1d(d_in, d_hid, 1)
        self.w_2 = nn.Conv1d(d_hid, d_in, 1)
        self.layer_norm = nn.LayerNorm(d_in)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x):
        out = self.w_2(F.relu(self.w_1(x.transpose(1, 2)))).transpose(1, 2)
        return self.layer_norm(self.dropout(out) + x)


class DecoderLayer(nn.Module):
    def __init__(self, d_model, d_inner, n_head, d_k, d_v, dropout=0.1):
        super().__init__()
        self.self_attn = MultiHeadAttention(n_head, d_model, d_k, d_v, dropout)
        self.pos_ffn = PositionwiseFeedForward(d_model, d_inner, dropout)

    def forward(self, x, non_pad_mask):
        # non_pad_mask: B x (T+1) x 1
        x = self.self_attn(x) * non_pad_mask
        return self.pos_ffn(x) * non_pad_mask


class Decoder(nn.Module):
    def __init__(self, d_feats, d_model, n_layers, n_head, d_k, d_v, max_timesteps, d_ffn):
        super().__init__()
        self.start_conv = nn.Conv1d(d_feats, d_model, 1)
        self.position_vec = nn.Embedding.from_pretrained(
            sinusoid_table(max_timesteps + 1, d_model), freeze=True
        )
        self.layer_stack = nn.ModuleList(
            [DecoderLayer(d_model, d_ffn, n_head, d_k, d_v) for _ in range(n_layers)]
        )

    def forward(self, decoder_input, padding_mask, pos_vec, obj_embedding):
        # decoder_input: B x D_in x T; padding_mask: B x 1 x (T+1); pos_vec: B x 1 x (T+1)
        emb = self.start_conv(decoder_input).transpose(1, 2)  # B x T x D
        emb = torch.cat((obj_embedding, emb), dim=1)  # B x (T+1) x D
        x = emb + self.position_vec(pos_vec).squeeze(1)
        non_pad_mask = padding_mask.transpose(1, 2).float()  # B x (T+1) x 1
        for layer in self.layer_stack:
            x = layer(x, non_pad_mask)
        return x


class TransformerDiffusionModel(nn.Module):
    def __init__(self, d_input_feats, d_feats, cfg):
        super().__init__()
        self.motion_transformer = Decoder(
            d_input_feats, cfg["d_model"], cfg["n_layers"], cfg["n_heads"], cfg["d_k"],
            cfg["d_v"], cfg["max_timesteps"], cfg["d_ffn"],
        )
        self.linear_out = nn.Linear(cfg["d_model"], d_feats)
        dim, time_dim = cfg["d_step_embedding"], cfg["d_step_hidden"]
        self.time_mlp = nn.Sequential(
            SinusoidalPosEmb(dim), nn.Linear(dim, time_dim), nn.GELU(),
            nn.Linear(time_dim, cfg["d_model"]),
        )

    def forward(self, src, noise_t, condition, padding_mask=None):
        src = torch.cat((src, condition), dim=-1)
        t_emb = self.time_mlp(noise_t)[:, None, :]  # B x 1 x D
        bs, num_steps = src.shape[0], src.shape[1] + 1
        if padding_mask is None:
            padding_mask = torch.ones(bs, 1, num_steps, dtype=torch.bool)
        pos_vec = (torch.arange(num_steps) + 1)[None, None, :].repeat(bs, 1, 1)
        data_input = src.transpose(1, 2).detach()
        feat = self.motion_transformer(data_input, padding_mask, pos_vec, obj_embedding=t_emb)
        return self.linear_out(feat[:, 1:])


def cosine_beta_schedule(timesteps, s=0.008):
    steps = timesteps + 1
    x = torch.linspace(0, timesteps, steps, dtype=torch.float64)
    alphas_cumprod = torch.cos(((x / timesteps) + s) / (1 + s) * math.pi * 0.5) ** 2
    alphas_cumprod = alphas_cumprod / alphas_cumprod[0]
    betas = 1 - (alphas_cumprod[1:] / alphas_cumprod[:-1])
    return torch.clip(betas, 0, 0.999)


class CondGaussianDiffusion(nn.Module):
    def __init__(self, d_feats, cfg, bps=None, timesteps=1000):
        super().__init__()
        if bps is not None:
            d_in, d_hidden, d_out = bps
            self.bps_encoder = nn.Sequential(
                nn.Linear(d_in, d_hidden), nn.ReLU(), nn.Linear(d_hidden, d_out)
            )
            d_input_feats = d_feats + 3 + d_out
        else:
            self.bps_encoder = None
            d_input_feats = 2 * d_feats
        self.denoise_fn = TransformerDiffusionModel(d_input_feats, d_feats, cfg)
        betas = cosine_beta_schedule(timesteps)
        alphas = 1.0 - betas
        ac = torch.cumprod(alphas, dim=0)
        ac_prev = F.pad(ac[:-1], (1, 0), value=1.0)
        self.num_timesteps = timesteps
        self.alphas_cumprod_f64 = ac.clone()
        reg = lambda name, val: self.register_buffer(name, val.to(torch.float32))
        reg("betas", betas)
        reg("alphas_cumprod", ac)
        reg("alphas_cumprod_prev", ac_prev)
        reg("sqrt_alphas_cumprod", torch.sqrt(ac))
        reg("sqrt_one_minus_alphas_cumprod", torch.sqrt(1.0 - ac))
        reg("log_one_minus_alphas_cumprod", torch.log(1.0 - ac))
        reg("sqrt_recip_alphas_cumprod", torch.sqrt(1.0 / ac))
        reg("sqrt_recipm1_alphas_cumprod", torch.sqrt(1.0 / ac - 1))
        post_var = betas * (1.0 - ac_prev) / (1.0 - ac)
        reg("posterior_variance", post_var)
        reg("posterior_log_variance_clipped", torch.log(post_var.clamp(min=1e-20)))
        reg("posterior_mean_coef1", betas * torch.sqrt(ac_prev) / (1.0 - ac))
        reg("posterior_mean_coef2", (1.0 - ac_prev) * torch.sqrt(alphas) / (1.0 - ac))
        reg("p2_loss_weight", (1 + ac / (1 - ac)) ** -0.0)

    def encode_condition(self, x_cond):
        if self.bps_encoder is None:
            return x_cond
        return torch.cat((x_cond[:, :, :3], self.bps_encoder(x_cond[:, :, 3:])), dim=-1)

    def model_x0(self, x, t, cond, padding_mask):
        steps = torch.full((x.shape[0],), t, dtype=torch.long)
        return self.denoise_fn(x, steps, cond, padding_mask).clamp(-1.0, 1.0)

    @torch.no_grad()
    def p_sample_loop(self, shape, x_cond, noise, padding_mask=None):
        """Reference DDPM; `noise(shape)` returns standard normals."""
        cond = self.encode_condition(x_cond)
        x = noise(shape)
        for t in reversed(range(self.num_timesteps)):
            x0 = self.model_x0(x, t, cond, padding_mask)
            mean = self.posterior_mean_coef1[t] * x0 + self.posterior_mean_coef2[t] * x
            if t > 0:
                x = mean + (0.5 * self.posterior_log_variance_clipped[t]).exp() * noise(shape)
            else:
                x = mean
        return x

    @torch.no_grad()
    def ddim_sample(self, shape, x_cond, noise, steps, eta, padding_mask=None, inpaint=None):
        """lucidrains' `ddim_sample`; `inpaint=(known, mask)` replaces entries."""
        cond = self.encode_condition(x_cond)
        times = torch.linspace(-1, self.num_timesteps - 1, steps=steps + 1)
        times = list(reversed(times.int().tolist()))
        x = noise(shape)
        ac = self.alphas_cumprod_f64
        for t, t_next in zip(times[:-1], times[1:]):
            x0 = self.model_x0(x, t, cond, padding_mask)
            if inpaint is not None:
                known, mask = inpaint
                x0 = x0 * (1 - mask) + known * mask
            if t_next < 0:
                x = x0
                continue
            alpha, alpha_next = ac[t].item(), ac[t_next].item()
            eps = (x * self.sqrt_recip_alphas_cumprod[t] - x0) / self.sqrt_recipm1_alphas_cumprod[t]
            sigma = eta * math.sqrt((1 - alpha / alpha_next) * (1 - alpha_next) / (1 - alpha))
            c = math.sqrt(max(1 - alpha_next - sigma**2, 0.0))
            x = x0 * np.float32(math.sqrt(alpha_next)) + eps * np.float32(c)
            if sigma > 0:
                x = x + noise(shape) * np.float32(sigma)
            if inpaint is not None:
                eps_known = noise(shape)
                noised = (known * self.sqrt_alphas_cumprod[t_next]
                          + eps_known * self.sqrt_one_minus_alphas_cumprod[t_next])
                x = x * (1 - mask) + noised * mask
        return x


class RowNoise:
    """One numpy legacy RandomState per batch row (matches omomo::sampler::RowNoise)."""

    def __init__(self, seeds):
        self.streams = [np.random.RandomState(s) for s in seeds]

    def __call__(self, shape):
        b, t, d = shape
        assert b == len(self.streams)
        rows = [s.standard_normal((t, d)) for s in self.streams]
        return torch.from_numpy(np.stack(rows)).float()
