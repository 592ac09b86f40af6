"""Per-stage wall times of one call, in milliseconds (the `timings_ms` of every JSON answer)."""

from __future__ import annotations

import time


class Timer:
    """Accumulates per-stage wall times in milliseconds."""

    def __init__(self) -> None:
        self.t0 = self.last = time.perf_counter()
        self.ms: dict[str, float] = {}

    def lap(self, stage: str) -> None:
        """Close the current stage."""
        now = time.perf_counter()
        self.ms[stage] = self.ms.get(stage, 0.0) + (now - self.last) * 1e3
        self.last = now

    def done(self) -> dict[str, float]:
        """Stage times plus the total."""
        self.ms["total"] = (time.perf_counter() - self.t0) * 1e3
        return {k: round(v, 4) for k, v in self.ms.items()}
