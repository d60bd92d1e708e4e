"""Named measurements and the targets on their figures, so each benchmark is added on its own.

A measurement is a function ``(quick) -> {figure: value}`` registered with `@measurement`;
a target is a bound on one figure registered with `target`. `run_bench` runs the chosen
measurements in registration order and judges every target whose figure was measured, so a
new benchmark (lockstep, real time, MCAP, replay, fuzz) is one module with one function and
its targets, imported in `uuv_hil/bench/__init__.py`. Targets are ratios or bounds measured in
the same run, because the machines are shared and noisy. A measurement that cannot take some
of its figures here (an optional dependency missing) leaves them out and says why in a `note`.
"""

from __future__ import annotations

import operator
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

Figures = dict[str, float]
_COMPARE = {">=": operator.ge, "<=": operator.le}
ROUNDS = 3  # a rate is the best of this many runs, taken in turns (`best_in_turns`)


@dataclass(frozen=True)
class Measurement:
    """One benchmark: `run(quick)` returns its figures; `quick` must keep it to a few seconds."""

    name: str
    run: Callable[[bool], Figures]
    summary: str


@dataclass(frozen=True)
class Target:
    """A bound a figure must meet: ``figure op bound`` with op ``>=`` or ``<=``."""

    figure: str
    op: str
    bound: float
    summary: str

    def passed(self, value: float) -> bool:
        return bool(_COMPARE[self.op](value, self.bound))


MEASUREMENTS: dict[str, Measurement] = {}
TARGETS: list[Target] = []
_NOTES: list[str] = []  # of the run_bench in progress


def note(text: str) -> None:
    """Say something about this run's figures in the report (e.g. which were skipped, why)."""
    _NOTES.append(text)


def measurement(name: str) -> Callable[[Callable[[bool], Figures]], Callable[[bool], Figures]]:
    """Register the decorated ``(quick) -> figures`` function as the measurement `name`."""

    def register(fn: Callable[[bool], Figures]) -> Callable[[bool], Figures]:
        if name in MEASUREMENTS:
            raise ValueError(f"measurement {name!r} is registered twice")
        MEASUREMENTS[name] = Measurement(name, fn, (fn.__doc__ or "").strip().splitlines()[0])
        return fn

    return register


def target(figure: str, op: str, bound: float, summary: str) -> None:
    """Register a target on a figure; it is judged whenever that figure is measured."""
    if op not in _COMPARE:
        raise ValueError(f"target op must be one of {tuple(_COMPARE)}, got {op!r}")
    TARGETS.append(Target(figure, op, bound, summary))


def best_in_turns(runs: dict[str, Callable[[], float]], rounds: int = ROUNDS) -> Figures:
    """Each run's best figure (the highest) over `rounds` rounds of all of them, taking
    turns: another job on the machine only ever slows a run down, and taking turns spreads
    it over all."""
    figures: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(rounds):
        for name, run in runs.items():
            figures[name].append(run())
    return {name: max(values) for name, values in figures.items()}


def judge(figures: Figures) -> dict[str, dict[str, Any]]:
    """Verdict of every target whose figure is among `figures`, keyed by figure."""
    return {
        t.figure: {
            "value": figures[t.figure],
            "bound": f"{t.op} {t.bound:g}",
            "passed": t.passed(figures[t.figure]),
            "summary": t.summary,
        }
        for t in TARGETS
        if t.figure in figures
    }


def run_bench(names: Sequence[str] | None = None, *, quick: bool = False) -> dict[str, Any]:
    """Run the named measurements (all when None) and return figures, targets and context."""
    chosen = list(MEASUREMENTS) if names is None else list(names)
    unknown = [n for n in chosen if n not in MEASUREMENTS]
    if unknown:
        raise ValueError(f"unknown measurement(s) {unknown}; known: {list(MEASUREMENTS)}")
    figures: Figures = {}
    durations: dict[str, float] = {}
    load_start = _load_average()
    _NOTES.clear()
    for name in chosen:
        start = time.perf_counter()
        figures.update(MEASUREMENTS[name].run(quick))
        durations[name] = time.perf_counter() - start
    return {
        **figures,
        "targets": judge(figures),
        "notes": list(_NOTES),
        "context": {
            "quick": quick,
            "measurements": chosen,
            "duration_s": durations,
            "python": platform.python_version(),
            "machine": platform.machine(),
            "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            # Other jobs' load moves every figure that waits for another process (the
            # lockstep ratios most): the 1-minute load average at the start and the end.
            "load_average": [load_start, _load_average()],
            "cpus": os.cpu_count(),
        },
    }


def _load_average() -> float | None:
    """The 1-minute load average (None where the OS has none)."""
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None


def format_report(report: dict[str, Any]) -> str:
    """The report as a plain-text table: figures, then each target with PASS or FAIL."""
    figures = {k: v for k, v in report.items() if k not in ("targets", "notes", "context")}
    width = max([len(k) for k in figures] + [len("figure")])
    lines = [f"{'figure':<{width}}  value", f"{'-' * width}  {'-' * 12}"]
    lines += [f"{k:<{width}}  {v:.6g}" for k, v in figures.items()]
    targets = report["targets"]
    if targets:
        lines += ["", f"{'target':<{width}}  {'bound':<10}  verdict"]
        for figure, t in targets.items():
            verdict = "PASS" if t["passed"] else "FAIL"
            lines.append(f"{figure:<{width}}  {t['bound']:<10}  {verdict}  ({t['summary']})")
        passed = sum(t["passed"] for t in targets.values())
        lines.append(f"{passed} of {len(targets)} targets met")
    load, cpus = report["context"].get("load_average"), report["context"].get("cpus")
    if load and None not in load:
        start, end = load
        lines.append(f"load average {start:.2f} at the start, {end:.2f} at the end ({cpus} CPUs)")
    notes = report.get("notes", [])
    if notes:
        lines += ["", *(f"note: {text}" for text in notes)]
    return "\n".join(lines)
