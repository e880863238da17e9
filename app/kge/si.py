"""Synaptic intelligence (Zenke, Poole & Ganguli 2017) for continual sessions (paper Eq. 8).

During a session, every optimiser step adds the path integral ω −= g·Δθ, where g is the gradient of the
loss *without* the penalty and Δθ the step actually taken. At the session's end each parameter's
importance grows by Ω += ω / ((θ_end − θ_start)² + ξ) (kept ≥ 0), and θ* ← θ_end. The next session adds
λ·Σ Ω (θ − θ*)² to its loss. Rows added for new entities or relations start with Ω = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor, nn


@dataclass
class SIState:
    """What survives a session: importance Ω and anchor θ* per parameter name."""

    omega: dict[str, Tensor] = field(default_factory=dict)  # Ω
    anchor: dict[str, Tensor] = field(default_factory=dict)  # θ*

    def grown_to(self, model: nn.Module) -> SIState:
        """Pad Ω with zeros and θ* with the current values for rows the model gained since."""
        omega, anchor = {}, {}
        for name, p in model.named_parameters():
            old_o, old_a = self.omega.get(name), self.anchor.get(name)
            if old_o is None:
                omega[name], anchor[name] = torch.zeros_like(p.data), p.data.clone()
                continue
            extra = p.shape[0] - old_o.shape[0]
            omega[name] = torch.cat([old_o, torch.zeros_like(p.data[old_o.shape[0]:])]) if extra else old_o.clone()
            anchor[name] = torch.cat([old_a, p.data[old_a.shape[0]:].clone()]) if extra else old_a.clone()
        return SIState(omega, anchor)


class SynapticIntelligence:
    """Tracks one session: call `add_penalty_gradient()` after the backward pass and `after_step()` after
    the optimiser's step.

    A batch's loss gradient reaches only the entity rows it scores, so a step may name them (`rows`): then ω
    is updated on those rows alone, with the same arithmetic, as every other row's loss gradient is exactly 0
    and adds nothing to its ω. That keeps the bookkeeping in proportion to the batch, not to the graph."""

    def __init__(self, model: nn.Module, prior: SIState | None, *, strength: float, xi: float) -> None:
        self.model, self.strength, self.xi = model, strength, xi
        self.prior = prior.grown_to(model) if prior is not None else None
        # 2λΩ, the penalty gradient's factor, computed once per session
        self._scaled = ({n: 2 * strength * o for n, o in self.prior.omega.items()}
                        if self.prior is not None and strength > 0 else {})
        self.start = {n: p.data.clone() for n, p in model.named_parameters()}
        self.path = {n: torch.zeros_like(p.data) for n, p in model.named_parameters()}  # ω
        self._before: dict[str, Tensor] = {}
        self._grad: dict[str, Tensor] = {}
        self._rows: dict[str, Tensor | None] = {}

    def add_penalty_gradient(self, rows: dict[str, Tensor] | None = None, *, value: bool = True) -> Tensor:
        """Record the data-loss gradients, then add the penalty's gradient 2λΩ(θ − θ*) in place.

        `rows`: per parameter name, the unique rows outside which its loss gradient is 0 (the rest of that
        parameter is then not copied). Returns the penalty's value (for logging; 0 unless `value`); done
        analytically so no second backward pass is needed."""
        penalty = torch.zeros(())
        for name, p in self.model.named_parameters():
            g = p.grad if p.grad is not None else torch.zeros_like(p.data)
            sel = (rows or {}).get(name)
            self._rows[name] = sel
            self._grad[name] = g.detach().clone() if sel is None else g[sel]
            self._before[name] = p.data.clone() if sel is None else p.data[sel]
            if name in self._scaled:
                diff = p.data - self.prior.anchor[name]
                if value:
                    penalty = penalty + (self.prior.omega[name] * diff.square()).sum()
                g.add_(self._scaled[name] * diff)
                if p.grad is None:
                    p.grad = g
        return self.strength * penalty

    def after_step(self) -> None:
        for name, p in self.model.named_parameters():
            sel = self._rows[name]
            if sel is None:
                self.path[name].sub_(self._grad[name] * (p.data - self._before[name]))
            else:
                self.path[name].index_add_(0, sel, self._grad[name] * (p.data[sel] - self._before[name]), alpha=-1)

    def finish(self) -> SIState:
        """Consolidate the session: the new Ω and θ* for the next one."""
        base = self.prior or SIState()
        omega, anchor = {}, {}
        for name, p in self.model.named_parameters():
            delta = (p.data - self.start[name]).square()
            gained = (self.path[name] / (delta + self.xi)).clamp(min=0)
            prev = base.omega.get(name)
            omega[name] = gained + (prev if prev is not None else 0)
            anchor[name] = p.data.clone()
        return SIState(omega, anchor)
