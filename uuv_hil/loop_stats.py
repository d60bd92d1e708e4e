"""How well a real-time loop keeps its schedule: lateness, end-time drift, CPU and memory.

`uuv-hil sim --stats-json PATH` fills one of these and writes it at exit, which is what the
real-time benchmark reads. Lateness goes into a fixed histogram (10 us bins up to 100 ms,
the maximum kept exactly), so a loop that runs for days costs the same memory as a minute.
"""

from __future__ import annotations

import json
import resource
import time
from pathlib import Path

import numpy as np

BIN_S = 1e-5
N_BINS = 10_000  # 0 .. 100 ms; later goes to the last bin (the exact maximum is kept)
_PAGE_MB = resource.getpagesize() / 2**20


def rss_mb() -> float:
    """Resident set size now (Linux /proc), else the peak so far (getrusage)."""
    try:
        with open("/proc/self/statm") as statm:
            return int(statm.read().split()[1]) * _PAGE_MB
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


class LoopStats:
    """Lateness of each iteration against its due time, and the process's CPU and RSS."""

    def __init__(self) -> None:
        self.histogram = np.zeros(N_BINS, dtype=np.int64)
        self.max_late_s = 0.0
        self.drift_s = 0.0
        self._wall0 = time.monotonic()
        self._cpu0 = time.process_time()
        self._rss0 = rss_mb()

    def begin(self) -> None:
        """Start the CPU and memory baselines (after start-up, when the loop is about to run)."""
        self._wall0, self._cpu0, self._rss0 = time.monotonic(), time.process_time(), rss_mb()

    def late(self, late_s: float) -> None:
        """One iteration ran late_s after it was due (negative: early, counted as 0)."""
        late_s = max(late_s, 0.0)
        self.max_late_s = max(self.max_late_s, late_s)
        self.histogram[min(int(late_s / BIN_S), N_BINS - 1)] += 1

    def percentile_ms(self, q: float) -> float:
        """The q-th percentile of lateness, to the upper edge of its 10 us bin."""
        cumulative = np.cumsum(self.histogram)
        if cumulative[-1] == 0:
            return 0.0
        index = int(np.searchsorted(cumulative, q / 100.0 * cumulative[-1]))
        if index == N_BINS - 1:  # the overflow bin: only the maximum is known
            return self.max_late_s * 1e3
        return min((index + 1) * BIN_S, self.max_late_s) * 1e3

    def report(self) -> dict[str, float]:
        """The figures: lateness percentiles, drift, CPU % of one core, RSS growth."""
        wall_s = time.monotonic() - self._wall0
        rss = rss_mb()
        return {
            "iterations": int(self.histogram.sum()),
            "late_ms_p50": self.percentile_ms(50),
            "late_ms_p99": self.percentile_ms(99),
            "late_ms_max": self.max_late_s * 1e3,
            "drift_ms": self.drift_s * 1e3,
            "cpu_percent": 100.0 * (time.process_time() - self._cpu0) / wall_s,
            "rss_start_mb": self._rss0,
            "rss_end_mb": rss,
            "rss_growth_mb": rss - self._rss0,
            "wall_s": wall_s,
        }

    def write(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.report(), indent=2) + "\n")
