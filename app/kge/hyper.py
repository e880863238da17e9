"""The hyper-parameters of the HAKE model and of its training: plain data, free of torch, so that the command
line can show them as defaults without loading it."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class HakeConfig:
    dim: int = 100  # d per part: entity rows are 2d, relation rows 3d
    gamma: float = 8.0  # the margin (α in the paper's Eq. 7; γ in official HAKE)
    epsilon: float = 2.0  # official HAKE: embedding range = (γ + ε) / d
    use_bias: bool = True  # official mixture-bias modulus; False = the paper's Eq. 2
    phase_weight: float = 0.5  # initial, × embedding range (official)
    modulus_weight: float = 1.0  # initial

    @property
    def embedding_range(self) -> float:
        return (self.gamma + self.epsilon) / self.dim

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 3000
    batch_size: int = 128
    negatives: int = 16
    lr: float = 2e-3
    # α in the self-adversarial softmax: 2 beat 1 and 3 on 10-fold Table 3, all three +0.014 and +0.021 for
    # two training seeds (bench/sweep_table3.jsonl)
    adversarial_temperature: float = 2.0
    seed: int = 0
    si_strength: float = 0.9  # λ in Eq. 8 (0: plain HAKE)
    si_xi: float = 1e-3  # ξ damping of the importance
    subsampling_start: int = 3  # frequency counts start here (official HAKE)

    def to_dict(self) -> dict:
        return asdict(self)
