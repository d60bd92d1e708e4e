"""Sweep scaling: variants per second with one worker against two, same variants, same run.

Both pools are started and warmed up (imports, numba cache) before any clock starts, so the
figure is the parallel speed-up of the runs themselves, what a long sweep sees. Each variant
is the thesis PD case 2 run for 30 simulated seconds, as a CI scenario would be (its own 10 s
take about 50 ms, short enough for the per-variant dispatch to show in the ratio). The two
pools take turns over several rounds and each keeps its best round: on a shared machine
another job's burst only ever slows a round down, and alternating spreads it over both.
"""

from __future__ import annotations

import time
from pathlib import Path

from uuv_hil.bench.registry import Figures, measurement, target
from uuv_hil.sweep import SweepPool

SCENARIO = (
    Path(__file__).resolve().parents[2]
    / "configs"
    / "scenarios"
    / "thesis"
    / "pd_thrusters_case2.toml"
)


def _round_variants_per_s(pool: SweepPool, n_variants: int, duration_s: float) -> float:
    """Throughput of one round of n_variants gains of the thesis PD on `pool`."""
    variants = [{"controller.k1": 4.0 + i, "duration_s": duration_s} for i in range(n_variants)]
    start = time.perf_counter()
    pool.run(SCENARIO, variants)
    return n_variants / (time.perf_counter() - start)


@measurement("sweep")
def sweep(quick: bool) -> Figures:
    """Sweep throughput with 1 and 2 worker processes (pd_thrusters_case2, direct)."""
    rounds, n_variants, duration_s = (4, 4, 30.0) if quick else (8, 8, 30.0)
    best = {1: 0.0, 2: 0.0}
    with SweepPool(1) as one, SweepPool(2) as two:
        one.warm()
        two.warm()
        for _ in range(rounds):
            for workers, pool in ((1, one), (2, two)):
                best[workers] = max(
                    best[workers], _round_variants_per_s(pool, n_variants, duration_s)
                )
    return {
        "sweep_variants_per_s_1_worker": best[1],
        "sweep_variants_per_s_2_workers": best[2],
        "sweep_scaling": best[2] / best[1],
    }


target("sweep_scaling", ">=", 1.8, "sweep throughput from 1 to 2 workers")
