"""HAKE scoring against a float64 reference, and its geometric properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from app.kge.functional import hake_distance_parts, hake_score

D, RANGE = 6, 0.5


def reference(h, r, t, *, gamma, wp, wm, use_bias):
    """Element by element, in float64, straight from Eq. 2/4 and the official mixture-bias form."""
    h_p, h_m = h[:D], h[D:]
    t_p, t_m = t[:D], t[D:]
    r_p, r_m, r_b = r[:D], np.abs(r[D : 2 * D]), r[2 * D :]
    s = math.pi / RANGE
    phase = sum(abs(math.sin((h_p[i] * s + r_p[i] * s - t_p[i] * s) / 2)) for i in range(D))
    if use_bias:
        r_b = np.maximum(np.minimum(r_b, 1.0), -r_m)
        diff = h_m * (r_m + r_b) - t_m * (1 - r_b)
    else:
        diff = h_m * r_m - t_m
    return gamma - (wp * phase + wm * math.sqrt(float((diff**2).sum())))


@pytest.mark.parametrize("use_bias", [True, False])
def test_batched_scores_match_the_float64_reference(use_bias):
    g = np.random.default_rng(0)
    heads, rel, tails = g.normal(size=(3, 2 * D)), g.normal(size=(3 * D,)), g.normal(size=(5, 2 * D))
    got = hake_score(
        torch.tensor(heads[:, None, :], dtype=torch.float32), torch.tensor(rel[None, None, :], dtype=torch.float32),
        torch.tensor(tails[None, :, :], dtype=torch.float32), gamma=8.0, phase_weight=0.7, modulus_weight=1.3,
        embedding_range=RANGE, use_bias=use_bias,
    )
    assert got.shape == (3, 5)  # one (h, r) against many tails, for a batch of heads
    want = [[reference(h, rel, t, gamma=8.0, wp=0.7, wm=1.3, use_bias=use_bias) for t in tails] for h in heads]
    np.testing.assert_allclose(got.numpy(), np.array(want), rtol=1e-5, atol=1e-5)


def test_phase_is_periodic_in_two_pi():
    g = torch.Generator().manual_seed(1)
    h, r, t = torch.randn(1, 1, 2 * D, generator=g), torch.randn(1, 1, 3 * D, generator=g), torch.randn(1, 4, 2 * D, generator=g)
    shifted = h.clone()
    shifted[..., :D] += 2 * RANGE  # 2π in radians
    a, _ = hake_distance_parts(h, r, t, embedding_range=RANGE)
    b, _ = hake_distance_parts(shifted, r, t, embedding_range=RANGE)
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)


def test_modulus_scales_between_hierarchy_levels():
    """t_m = h_m ∘ r_m (a child one level down) is at modulus distance 0; any other t is farther."""
    h_m, r_m = torch.rand(D) + 0.5, torch.rand(D) + 0.5
    phase = torch.zeros(D)
    h = torch.cat([phase, h_m])[None, None]
    r = torch.cat([phase, r_m, torch.zeros(D)])[None, None]
    child = torch.cat([phase, h_m * r_m])
    other = torch.cat([phase, h_m * r_m * 1.5])
    _, mod = hake_distance_parts(h, r, torch.stack([child, other])[None], embedding_range=RANGE, use_bias=False)
    assert mod[0, 0].item() == pytest.approx(0.0, abs=1e-6) and mod[0, 1] > 0.1
