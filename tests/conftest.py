"""Shared fixtures: the repository's configs and a clean CLI invocation."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from firmware_stub.vehicle import Vehicle, load_vehicle

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
VEHICLES = CONFIGS / "vehicles"
THESIS_SCENARIOS = CONFIGS / "scenarios" / "thesis"


@pytest.fixture(scope="session")
def thesis_vehicle() -> Vehicle:
    return load_vehicle(VEHICLES / "thesis_uuv.toml")


def run_cli(
    *args: str, cwd: Path = ROOT, timeout: float = 60.0, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """Run `uuv-hil ARGS` in a subprocess, as a user would (env: the whole environment)."""
    return subprocess.run(
        [sys.executable, "-m", "uuv_hil", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )
