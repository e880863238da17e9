"""Synaptic intelligence on a problem small enough to do by hand; tensor growth keeps importance."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from app.kge.hyper import HakeConfig
from app.kge.model import HakeModel
from app.kge.si import SIState, SynapticIntelligence


class One(nn.Module):
    def __init__(self, value: float) -> None:
        super().__init__()
        self.theta = nn.Parameter(torch.tensor([value]))


def sgd_steps(model, si, lr, steps, target):
    for _ in range(steps):
        model.zero_grad()
        ((model.theta - target) ** 2).sum().backward()
        si.add_penalty_gradient()
        with torch.no_grad():
            model.theta -= lr * model.theta.grad
        si.after_step()


def test_importance_matches_the_hand_computed_path_integral():
    # L = (θ − 1)², θ₀ = 0, SGD lr 0.25: g₀ = −2, θ₁ = 0.5; g₁ = −1, θ₂ = 0.75.
    # ω = −Σ g·Δθ = −(−2·0.5) − (−1·0.25) = 1.25; Δθ_total = 0.75; Ω = 1.25 / (0.75² + ξ).
    model = One(0.0)
    si = SynapticIntelligence(model, None, strength=1.0, xi=0.1)
    sgd_steps(model, si, lr=0.25, steps=2, target=1.0)
    state = si.finish()
    assert model.theta.item() == pytest.approx(0.75)
    assert state.omega["theta"].item() == pytest.approx(1.25 / (0.75**2 + 0.1))
    assert state.anchor["theta"].item() == pytest.approx(0.75)


def test_the_penalty_pulls_towards_the_anchor_and_its_gradient_is_not_counted_in_omega():
    model = One(0.75)
    prior = SIState({"theta": torch.tensor([2.0])}, {"theta": torch.tensor([0.75])})
    si = SynapticIntelligence(model, prior, strength=1.0, xi=0.1)
    model.zero_grad()
    ((model.theta - 3.0) ** 2).sum().backward()  # data gradient: 2·(0.75 − 3) = −4.5
    si.add_penalty_gradient()  # penalty gradient at the anchor is 0
    assert model.theta.grad.item() == pytest.approx(-4.5)
    with torch.no_grad():
        model.theta -= 0.1 * model.theta.grad  # θ = 1.2
    si.after_step()
    model.zero_grad()
    ((model.theta - 3.0) ** 2).sum().backward()  # data gradient −3.6; penalty 2·1·2·(1.2 − 0.75) = 1.8
    si.add_penalty_gradient()
    assert model.theta.grad.item() == pytest.approx(-3.6 + 1.8)
    assert si.path["theta"].item() == pytest.approx(4.5 * 0.45)  # only the data gradient enters ω


def test_growth_adds_fresh_rows_with_zero_importance_and_keeps_the_old_ones():
    gen = torch.Generator().manual_seed(0)
    model = HakeModel(HakeConfig(dim=4), 3, 2, generator=gen)
    old_entities = model.entity.detach().clone()
    state = SIState({n: torch.ones_like(p) for n, p in model.named_parameters()},
                    {n: p.detach().clone() for n, p in model.named_parameters()})
    assert model.grow(5, 3, generator=gen) == (2, 1)
    assert model.entity.shape == (5, 8) and model.relation.shape == (3, 12)
    torch.testing.assert_close(model.entity[:3].detach(), old_entities)
    grown = state.grown_to(model)
    assert grown.omega["entity"].shape == (5, 8)
    assert grown.omega["entity"][:3].eq(1).all() and grown.omega["entity"][3:].eq(0).all()
    assert grown.omega["relation"][2:].eq(0).all()
    torch.testing.assert_close(grown.anchor["entity"][3:], model.entity[3:].detach())


def test_naming_the_rows_with_a_gradient_gives_the_same_path_integral_as_the_whole_table():
    # Embedding-style gradients reach a few rows per step; SI told those rows must end exactly where it ends
    # copying every row, with the prior's penalty pulling on all of them.
    def run(named: bool) -> tuple[SIState, SIState]:
        gen = torch.Generator().manual_seed(0)
        model = HakeModel(HakeConfig(dim=4), 20, 2, generator=gen)
        prior = SIState({n: torch.rand(p.shape, generator=gen) for n, p in model.named_parameters()},
                        {n: p.detach().clone() + 0.01 for n, p in model.named_parameters()})
        si = SynapticIntelligence(model, prior, strength=0.9, xi=1e-3)
        opt = torch.optim.Adam(model.parameters(), lr=0.01)
        for step in range(6):
            rows = torch.tensor([step, step + 1, 7])
            opt.zero_grad(set_to_none=False)
            model.score(rows[:2, None], torch.tensor([[1]]), rows[2:, None]).sum().backward()
            si.add_penalty_gradient({"entity": rows.unique()} if named else None)
            opt.step()
            si.after_step()
        return si.finish(), prior

    (named, _), (whole, prior) = run(True), run(False)
    for name in whole.omega:
        assert torch.equal(named.omega[name], whole.omega[name]) and torch.equal(named.anchor[name], whole.anchor[name])
    gained = whole.omega["entity"] - prior.omega["entity"]
    assert gained[:8].count_nonzero() > 0 and gained[8:].count_nonzero() == 0  # rows 0–7 scored, the rest not
