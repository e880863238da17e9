"""Pure HAKE interaction functions (paper Eq. 1–6; official HAKE `codes/models.py`).

Shapes broadcast: `h: (batch, 1 | n, 2d)`, `r: (batch, 1, 3d)`, `t: (batch, n | 1, 2d)` → scores `(batch, n)`.
An entity row is `[phase | modulus]` (d each), a relation row `[phase | modulus | bias]`. Phases are stored
in the embedding range and scaled to radians by `π / embedding_range`.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor


def split_entity(e: Tensor) -> tuple[Tensor, Tensor]:
    phase, modulus = torch.chunk(e, 2, dim=-1)
    return phase, modulus


def split_relation(r: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    phase, modulus, bias = torch.chunk(r, 3, dim=-1)
    return phase, modulus, bias


def hake_distance_parts(
    h: Tensor, r: Tensor, t: Tensor, *, embedding_range: float, use_bias: bool = True
) -> tuple[Tensor, Tensor]:
    """The two distances before weighting: (phase Σ|sin((h_p + r_p − t_p)/2)|,  modulus ‖…‖₂).

    Eq. 4 (phase) and Eq. 2 (modulus, `use_bias=False`) or the official mixture-bias form
    ‖h_m∘(r_m + r_b) − t_m∘(1 − r_b)‖₂ with r_m = |r_m|, r_b = clamp(r_b, max=1), r_b ≥ −r_m.
    """
    scale = math.pi / embedding_range
    h_p, h_m = split_entity(h)
    t_p, t_m = split_entity(t)
    r_p, r_m, r_b = split_relation(r)
    phase = torch.sin((h_p * scale + r_p * scale - t_p * scale) / 2).abs().sum(dim=-1)  # Eq. 4
    r_m = r_m.abs()
    if use_bias:
        r_b = torch.maximum(r_b.clamp(max=1.0), -r_m)
        modulus = torch.linalg.vector_norm(h_m * (r_m + r_b) - t_m * (1 - r_b), dim=-1)
    else:
        modulus = torch.linalg.vector_norm(h_m * r_m - t_m, dim=-1)  # Eq. 2
    return phase, modulus


def hake_score(
    h: Tensor,
    r: Tensor,
    t: Tensor,
    *,
    gamma: float,
    phase_weight: Tensor | float,
    modulus_weight: Tensor | float,
    embedding_range: float,
    use_bias: bool = True,
) -> Tensor:
    """Plausibility γ − (w_p·d_phase + w_m·d_modulus): Eq. 5–6 shifted by the margin γ (α in Eq. 7)."""
    phase, modulus = hake_distance_parts(h, r, t, embedding_range=embedding_range, use_bias=use_bias)
    return gamma - (phase * phase_weight + modulus * modulus_weight)
