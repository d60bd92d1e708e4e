"""`uuv-hil bench`: the report's shape and the target bookkeeping (no timing asserts)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from uuv_hil.bench import MEASUREMENTS, format_report, run_bench
from uuv_hil.bench.registry import judge, measurement, target
from uuv_hil.cli import main

PHYSICS_KEYS = (
    "physics_us_per_step",
    "physics_baseline_us_per_step",
    "physics_speedup",
    "physics_max_abs_diff",
)


def test_quick_bench_writes_json_with_physics_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bench" / "out.json"
    assert main(["bench", "--quick", "--only", "physics", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert all(math.isfinite(report[key]) for key in PHYSICS_KEYS)
    assert report["physics_max_abs_diff"] <= 1e-9
    assert set(report["targets"]) == {"physics_speedup", "physics_max_abs_diff"}
    assert report["targets"]["physics_max_abs_diff"]["passed"]
    assert report["context"]["quick"] is True
    printed = capsys.readouterr().out
    assert "physics_speedup" in printed and "targets met" in printed


def test_targets_are_judged_only_when_their_figure_is_measured() -> None:
    verdicts = judge({"physics_speedup": 10.0, "unrelated": 1.0})
    assert set(verdicts) == {"physics_speedup"}
    assert verdicts["physics_speedup"]["passed"] is False
    assert verdicts["physics_speedup"]["bound"] == ">= 50"
    verdicts = judge({"physics_speedup": 80.0, "physics_max_abs_diff": 2e-9})
    assert verdicts["physics_speedup"]["passed"]
    assert not verdicts["physics_max_abs_diff"]["passed"]


def test_report_table_marks_failures() -> None:
    figures = {"physics_speedup": 10.0}
    table = format_report({**figures, "targets": judge(figures), "context": {}})
    assert "FAIL" in table and "0 of 1 targets met" in table


def test_unknown_measurement_is_refused() -> None:
    assert "physics" in MEASUREMENTS
    with pytest.raises(ValueError, match="unknown measurement"):
        run_bench(["no_such_bench"], quick=True)


def test_registry_refuses_duplicates_and_unknown_operators() -> None:
    with pytest.raises(ValueError, match="registered twice"):
        measurement("physics")(lambda quick: {})
    with pytest.raises(ValueError, match="op must be one of"):
        target("physics_speedup", "==", 50.0, "not a comparison the registry knows")
