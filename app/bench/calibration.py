"""How far a method's probabilities can be taken at their word, per row (gripper, force, component).

An MES client that asks an engineer whenever the chosen gripper's probability is under a threshold needs that
probability to mean what it says: of the answers given at 0.8, about 8 in 10 right. Measured here:
- the log loss, the mean of −ln p(expert's answer) (lower is better; it punishes a confident error most);
- the expected calibration error (ECE): the answers binned by their top probability into ten equal-width
  bins, the mean over answers of |bin accuracy − bin mean probability|;
- what a threshold of `FLAG_BELOW` would do: the share of answers it sends to a person, and how many of the
  wrong ones are among them.
"""

from __future__ import annotations

import math
from collections import defaultdict

FLAG_BELOW = 0.9
BINS = 10
FLOOR = 1e-12  # the probability of an expert's answer the method did not offer at all, for the log loss


class Calibration:
    """Answers collected per row; `summary` reports each row's figures."""

    def __init__(self) -> None:
        self.answers: dict[str, list[tuple[float, bool, float]]] = defaultdict(list)  # (top p, right, p of the truth)

    def add(self, row: str, names: list[str], probabilities: list[float], want: str) -> None:
        """One answer: candidates best first with their probabilities, and the expert's choice."""
        truth = probabilities[names.index(want)] if want in names else 0.0
        self.answers[row].append((probabilities[0] if probabilities else 0.0, bool(names) and names[0] == want, truth))

    def summary(self) -> dict[str, dict[str, float]]:
        return {row: self._figures(a) for row, a in self.answers.items()}

    @staticmethod
    def _figures(answers: list[tuple[float, bool, float]]) -> dict[str, float]:
        n = len(answers)
        bins: list[list[tuple[float, bool]]] = [[] for _ in range(BINS)]
        for top, right, _ in answers:
            bins[min(int(top * BINS), BINS - 1)].append((top, right))
        ece = sum(abs(sum(r for _, r in b) - sum(p for p, _ in b)) for b in bins) / n
        flagged = [right for top, right, _ in answers if top < FLAG_BELOW]
        return {
            "n": n,
            "accuracy": sum(r for _, r, _ in answers) / n,
            "mean_probability": sum(p for p, _, _ in answers) / n,
            "log_loss": -sum(math.log(max(t, FLOOR)) for _, _, t in answers) / n,
            "ece": ece,
            "flagged_share": len(flagged) / n,
            "wrong": sum(not r for _, r, _ in answers),
            "wrong_flagged": sum(not r for r in flagged),
        }
