"""``sampler``: many futures of one observed motion, drawn from a latent code (docs/diverse.md).

One network, two training objectives (``objective``), compared on CMU in docs/diverse.md:

- ``best_of_k`` (the default): a conditional generator trained on the best of ``train_samples``
  futures drawn per window (the min-over-K reconstruction of GSPS and DivSamp: only the sample
  nearest the truth is pulled to it, so the others are free to cover other futures) plus DLow's
  diversity term ``mean_{i<j} exp(-d_ij / diversity_scale)`` over the pairs of those samples
  (d_ij: the L2 distance of the two whole futures, as the protocol's APD, over sqrt(frames): the
  RMS over frames of their per-frame distance), which keeps them apart, and the mean distance of
  every sample to the truth weighted ``sample_weight``, which keeps them all near real futures.
- ``cvae``: a conditional VAE: a posterior encoder sees the true future, the decoder reconstructs
  it from the posterior's code, KL(q || N(0, I)) weighted ``kl_weight``; samples decode codes of
  the prior.

The network: the observed frames relative to the last one, cut to the first ``past_coefficients``
coefficients of their DCT over time, beside the last frame itself, are encoded by an MLP to a
condition h; the decoder maps (h, z), z ~ N(0, I) of ``latent_dim``, to the first
``dct_coefficients`` DCT coefficients of the future's offsets from the last observed frame, over
``future_frames`` frames (a smooth future by construction); ``dropout`` in every block holds off
learning a small training set by heart. ``forward`` (the deterministic
forecast: ``Predictor.predict``) decodes z = 0, the prior's mode, trained towards the mean future
by a plain reconstruction term (``mean_weight``), so the same checkpoint gives one forecast and
many. Longer horizons than ``future_frames`` roll out, each sample on its own.

Distances of futures are L2 norms of their difference over all frames and features (over
sqrt(frames): the RMS of the per-frame distance, the protocol's ADE in normalised units and
read in RMS), columns scaled by ``dim_weights``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from shapecast.models.base import ModelConfig, MotionModel, with_future_term
from shapecast.models.dct_mlp import dct_matrix
from shapecast.models.registry import register_model

__all__ = ["SamplerConfig", "Sampler", "OBJECTIVES"]

OBJECTIVES = ("best_of_k", "cvae")


@dataclass
class SamplerConfig(ModelConfig):
    future_frames: int = 100
    objective: str = "best_of_k"
    latent_dim: int = 32
    hidden: int = 512
    encoder_blocks: int = 2
    decoder_blocks: int = 2
    dropout: float = 0.0  # in every block, training only
    past_coefficients: int = 0  # 0: all past_frames
    dct_coefficients: int = 20
    train_samples: int = 10
    diversity_weight: float = 1.0
    diversity_scale: float = 0.5
    sample_weight: float = 0.2
    kl_weight: float = 0.1
    mean_weight: float = 1.0


class _Block(nn.Module):
    """x: (N, H) -> x + Linear(Dropout(GELU(LayerNorm(x))))."""

    def __init__(self, width: int, dropout: float):
        super().__init__()
        self.norm = nn.LayerNorm(width)
        self.drop = nn.Dropout(dropout)
        self.fc = nn.Linear(width, width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.fc(self.drop(nn.functional.gelu(self.norm(x))))


def _mlp(n_in: int, width: int, blocks: int, n_out: int, dropout: float = 0.0) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(n_in, width), *[_Block(width, dropout) for _ in range(blocks)], nn.GELU(), nn.Linear(width, n_out)
    )


@register_model("sampler")
class Sampler(MotionModel):
    config_class = SamplerConfig
    stochastic = True

    def __init__(self, config: SamplerConfig):
        super().__init__(config)
        c = config
        if c.objective not in OBJECTIVES:
            raise ValueError(f"sampler objective must be one of {', '.join(OBJECTIVES)}, got {c.objective!r}")
        if not 0 <= c.past_coefficients <= c.past_frames:
            raise ValueError(
                f"past_coefficients must be in 0..past_frames={c.past_frames} (0: all), got {c.past_coefficients}"
            )
        past_coefficients = c.past_coefficients or c.past_frames
        if not 1 <= c.dct_coefficients <= c.future_frames:
            raise ValueError(
                f"dct_coefficients must be in 1..future_frames={c.future_frames}, got {c.dct_coefficients}"
            )
        if c.train_samples < 1 or (c.objective == "best_of_k" and c.train_samples < 2):
            raise ValueError(f"train_samples must be >= 2 for best_of_k (>= 1 for cvae), got {c.train_samples}")
        d = c.input_dim
        self.register_buffer("past_dct", dct_matrix(c.past_frames)[:past_coefficients], persistent=False)  # (Cp, T_in)
        self.register_buffer(
            "future_idct", dct_matrix(c.future_frames)[: c.dct_coefficients].T.contiguous(), persistent=False
        )  # (F, C)
        self.encoder = _mlp(
            (past_coefficients + 1) * d + c.num_actions, c.hidden, c.encoder_blocks, c.hidden, c.dropout
        )
        self.decoder = _mlp(c.hidden + c.latent_dim, c.hidden, c.decoder_blocks, c.dct_coefficients * d, c.dropout)
        if c.objective == "cvae":
            self.posterior = _mlp(c.hidden + c.dct_coefficients * d, c.hidden, 1, 2 * c.latent_dim)

    @property
    def native_frames(self) -> int:
        return self.config.future_frames

    def condition(self, past: torch.Tensor, action: torch.Tensor | None = None) -> torch.Tensor:
        """past: (B, past_frames, D) -> h (B, hidden): the observed motion relative to its last
        frame, as DCT coefficients, beside the last frame."""
        last = past[:, -1]
        coefficients = self.past_dct.to(past) @ (past - past[:, -1:])  # (B, Cp, D)
        parts = [coefficients.flatten(1), last]
        one_hot = self.action_one_hot(action, past.shape[0], past)
        if one_hot is not None:
            parts.append(one_hot)
        return self.encoder(torch.cat(parts, dim=-1))

    def coefficients(self, h: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """h: (N, hidden), z: (N, latent_dim) -> (N, dct_coefficients, D): the DCT coefficients of
        the future's offsets from the last observed frame."""
        return self.decoder(torch.cat([h, z], dim=-1)).view(-1, self.config.dct_coefficients, self.config.input_dim)

    def decode(self, h: torch.Tensor, z: torch.Tensor, last: torch.Tensor, frames: int) -> torch.Tensor:
        """h: (N, hidden), z: (N, latent_dim), last: (N, D) the last observed frame -> (N, frames, D)."""
        return self.future_idct[:frames].to(h) @ self.coefficients(h, z) + last[:, None]

    def predict_native(self, past: torch.Tensor, frames: int, action=None) -> torch.Tensor:
        """The deterministic forecast: past (B, past_frames, D) -> (B, frames, D), z = 0."""
        h = self.condition(past, action)
        return self.decode(h, h.new_zeros(h.shape[0], self.config.latent_dim), past[:, -1], frames)

    @torch.no_grad()
    def sample(
        self,
        past: torch.Tensor,
        frames: int,
        k: int,
        generator: torch.Generator | None = None,
        action: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """past: (B, T_in >= past_frames, D) normalised -> (B, k, frames, D) normalised futures, the
        codes drawn from ``generator`` (None: torch's global one). Past ``future_frames`` each
        sample rolls out on its own, a fresh code per chunk."""
        context = self._check_past(past)
        if frames < 1 or k < 1:
            raise ValueError(f"frames and k must be >= 1, got {frames} and {k}")
        b, c = context.shape[0], self.config
        floor = self.floor_increments(context, frames)
        floor = None if floor is None else floor.repeat_interleave(k, 0)
        anchor = context[:, -1:] if c.relative_input else None
        context = self.relative(context)
        h = self.condition(context, action).repeat_interleave(k, 0)  # (B*k, hidden)
        context = context.repeat_interleave(k, 0)
        chained = None if action is None else torch.as_tensor(action).repeat_interleave(k, 0)
        outputs, produced = [], 0
        while produced < frames:
            n = min(c.future_frames, frames - produced)
            z = torch.randn(b * k, c.latent_dim, generator=generator, device=h.device, dtype=h.dtype)
            out = self.decode(h, z, context[:, -1], n) + self.floor_chunk(floor, produced, n)
            outputs.append(out)
            produced += n
            if produced < frames:
                context = torch.cat([context, out], dim=1)[:, -c.past_frames :]
                h = self.condition(context, chained)
        pred = torch.cat(outputs, dim=1).view(b, k, frames, -1)
        return pred if anchor is None else pred + anchor[:, None]

    def loss(self, past, future, action=None, dim_weights=None, future_term=None):
        """past: (B, T_in, D), future: (B, future_frames, D) normalised -> (loss, terms).

        Distances are taken on the DCT coefficients: the basis is orthonormal over the
        ``future_frames`` frames, so a future's L2 distance to the truth is that of its
        coefficients to the truth's, with the truth's part outside the basis added (five times
        less to compute than on the frames, for the same numbers)."""
        c = self.config
        context = self.relative(self._check_past(past))
        target = future - past[:, -1:] if c.relative_input else future
        floor = self.floor_increments(self._check_past(past), future.shape[1])
        if floor is not None:  # the network's futures ride on the floor: it learns what is left
            target = target - floor
        b, frames = target.shape[0], target.shape[1]
        if frames != c.future_frames:
            raise ValueError(f"sampler trains on future_frames={c.future_frames} frames, got {frames}")
        h = self.condition(context, action)
        last = context[:, -1]
        w = torch.ones(c.input_dim, device=h.device, dtype=h.dtype) if dim_weights is None else dim_weights.to(h)
        offsets = (target - last[:, None]) * w  # (B, F, D)
        truth = self.future_idct.T.to(h) @ offsets  # (B, C, D)
        outside = (offsets.square().sum((1, 2)) - truth.square().sum((1, 2))).clamp_min(0)  # (B,)

        def distance(coefficients: torch.Tensor) -> torch.Tensor:
            """(B, ..., C, D) -> (B, ...): RMS over frames of the per-frame distance to the truth."""
            extra = coefficients.ndim - 3
            gap = (coefficients * w - truth.view(b, *[1] * extra, *truth.shape[1:])).square().sum((-1, -2))
            return (gap + outside.view(b, *[1] * extra)).clamp_min(1e-12).sqrt() / frames**0.5

        mean = self.coefficients(h, h.new_zeros(b, c.latent_dim))
        mean_term = distance(mean).mean()
        terms = {"mean": mean_term.detach()}
        if c.objective == "best_of_k":
            k = c.train_samples
            z = torch.randn(b * k, c.latent_dim, device=h.device, dtype=h.dtype)
            samples = self.coefficients(h.repeat_interleave(k, 0), z).view(b, k, *mean.shape[1:])  # (B, K, C, D)
            each = distance(samples)  # (B, K)
            recon = each.min(dim=1).values.mean()
            # Pairwise distances of whole futures (the protocol's APD), RMS over frames: |a - b|^2
            # = |a|^2 + |b|^2 - 2 a.b of the coefficients.
            flat = (samples * w).flatten(2)
            gram = flat @ flat.transpose(1, 2)  # (B, K, K)
            norms = gram.diagonal(dim1=1, dim2=2)
            i, j = torch.triu_indices(k, k, 1, device=h.device)
            pair = (norms[:, i] + norms[:, j] - 2 * gram[:, i, j]).clamp_min(1e-12).sqrt() / frames**0.5  # (B, pairs)
            spread = torch.exp(-pair / c.diversity_scale).mean()
            # Every sample pulled weakly to the truth: without it nothing holds the ones that are
            # never the best, and the diversity term drives them arbitrarily far (APD 3x the spread
            # of real futures on CMU, docs/diverse.md).
            held = each.mean()
            total = recon + c.diversity_weight * spread + c.sample_weight * held
            terms.update(best_of_k=recon.detach(), diversity=spread.detach(), every_sample=held.detach())
        else:
            mu, log_var = self.posterior(torch.cat([h, (truth / w.clamp_min(1e-12)).flatten(1)], dim=-1)).chunk(
                2, dim=-1
            )
            z = mu + torch.randn_like(mu) * (0.5 * log_var).exp()
            recon = distance(self.coefficients(h, z)).mean()
            kl = 0.5 * (mu.square() + log_var.exp() - 1.0 - log_var).sum(-1).mean()
            total = recon + c.kl_weight * kl
            terms.update(recon=recon.detach(), kl=kl.detach())
        total = total + c.mean_weight * mean_term
        if future_term is None:
            return total, terms
        pred = self.future_idct.to(h) @ mean + last[:, None] + (0.0 if floor is None else floor)
        return with_future_term(total, terms, pred + past[:, -1:] if c.relative_input else pred, future_term)
