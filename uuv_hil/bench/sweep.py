"""Sweep scaling: variants per second with one worker against two, same variants, same run.

Both pools are started and warmed up (imports, numba cache) before any clock starts, so the
figure is the parallel speed-up of the runs themselves, what a long sweep sees. Each variant
is the thesis PD case 2 run for 30 simulated seconds, as a CI scenario would be (its own 10 s
take about 50 ms, short enough for the per-variant dispatch to show in the ratio), sixteen
to a round, so that the round's tail (one worker finishing its last variant while the other
waits) costs about 2 % instead of the 4-8 % of eight to a round. The two pools take turns
over several rounds and each keeps its best round: on a shared machine another job's burst
only ever slows a round down, and alternating spreads it over both.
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


def _round(pool: SweepPool, n_variants: int, duration_s: float) -> tuple[float, float]:
    """One round of n_variants gains of the thesis PD on `pool`: (variants per second, the
    variants' mean own run time in s)."""
    variants = [{"controller.k1": 4.0 + i, "duration_s": duration_s} for i in range(n_variants)]
    start = time.perf_counter()
    rows = pool.run(SCENARIO, variants)
    throughput = n_variants / (time.perf_counter() - start)
    return throughput, sum(row["wall_s"] for row in rows) / n_variants


@measurement("sweep")
def sweep(quick: bool) -> Figures:
    """Sweep throughput with 1 and 2 worker processes (pd_thrusters_case2, direct).

    `sweep_run_slowdown` is how much longer a variant's own run takes when two run at once
    (each pool's best round): what the machine gives two busy cores. `sweep_pool_efficiency`
    is the scaling over the 2 / slowdown the runs themselves allow: 1 when the pool loses
    nothing to dispatch and collection.
    """
    rounds, n_variants, duration_s = (4, 4, 30.0) if quick else (6, 16, 30.0)
    best = {1: (0.0, 0.0), 2: (0.0, 0.0)}
    with SweepPool(1) as one, SweepPool(2) as two:
        one.warm()
        two.warm()
        for _ in range(rounds):
            for workers, pool in ((1, one), (2, two)):
                best[workers] = max(best[workers], _round(pool, n_variants, duration_s))
    (one_rate, one_run_s), (two_rate, two_run_s) = best[1], best[2]
    scaling, slowdown = two_rate / one_rate, two_run_s / one_run_s
    return {
        "sweep_variants_per_s_1_worker": one_rate,
        "sweep_variants_per_s_2_workers": two_rate,
        "sweep_scaling": scaling,
        "sweep_run_slowdown": slowdown,
        "sweep_pool_efficiency": scaling * slowdown / 2.0,
    }


target("sweep_scaling", ">=", 1.8, "sweep throughput from 1 to 2 workers")
