"""Reconnect delays: exponential from `first_s`, capped at `max_s`, reset after success, with
optional seeded jitter (a fleet of ground stations should not hammer a caster in step)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Backoff"]


@dataclass
class Backoff:
    first_s: float = 0.5
    max_s: float = 8.0
    jitter_frac: float = 0.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    _next_s: float | None = None

    def next_delay_s(self) -> float:
        d = self.first_s if self._next_s is None else self._next_s
        self._next_s = min(d * 2.0, self.max_s)
        if self.jitter_frac > 0:
            d *= 1.0 + self.jitter_frac * float(self.rng.uniform(-1.0, 1.0))
        return d

    def reset(self) -> None:
        self._next_s = None
