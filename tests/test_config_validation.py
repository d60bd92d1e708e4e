"""Bad vehicle and scenario files: one line naming the file, the key and the problem, exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from firmware_stub.config import ConfigError
from firmware_stub.vehicle import load_vehicle
from tests.conftest import THESIS_SCENARIOS, VEHICLES, run_cli

THESIS = (VEHICLES / "thesis_uuv.toml").read_text()

# (case id, edit applied to the thesis vehicle file, key named, words in the problem)
VEHICLE_CASES = [
    (
        "unknown key",
        lambda t: t.replace("mass_kg = 27.385", "mass_kg = 27.385\ncolour = 1"),
        "rigid_body.colour",
        "unknown key",
    ),
    ("missing key", lambda t: t.replace("mass_kg = 27.385", ""), "rigid_body.mass_kg", "missing"),
    (
        "wrong type",
        lambda t: t.replace("mass_kg = 27.385", 'mass_kg = "heavy"'),
        "rigid_body.mass_kg",
        "expected a number",
    ),
    (
        "non-SI unit key",
        lambda t: t.replace("inertia_kg_m2 =", "inertia_kg_mm2 ="),
        "rigid_body.inertia_kg_mm2",
        "non-SI",
    ),
    (
        "inertia in kg mm^2",
        lambda t: t.replace(
            "0.235073453, 0.213350814, 0.234702781", "235073.453, 213350.814, 234702.781"
        ),
        "rigid_body.inertia_kg_m2",
        "kg mm^2",
    ),
    (
        "negative mass",
        lambda t: t.replace("mass_kg = 27.385", "mass_kg = -1.0"),
        "rigid_body.mass_kg",
        "> 0",
    ),
    (
        "not positive definite",
        lambda t: t.replace(
            "r_G_m = [0.0, 0.0, 0.0]",
            "r_G_m = [0.0, 0.0, 0.0]\nproducts_of_inertia_kg_m2 = [5.0, 5.0, 5.0]",
        ),
        "rigid_body",
        "positive definite",
    ),
    (
        "zero direction",
        lambda t: (
            t.replace("direction = [1.0, 0.0, 0.0]", "direction = [0.0, 0.0, 1.0]")
            .replace("direction = [0.0, 0.0, -1.0]", "direction = [0.0, 0.0, 1.0]")
            .replace("position_m = [-0.2, -0.13285, -0.0125]", "position_m = [0.0, 0.0, 0.0]")
            .replace("position_m = [-0.2, 0.13285, -0.0125]", "position_m = [0.0, 0.0, 0.0]")
            .replace("position_m = [0.145, 0.0, 0.1]", "position_m = [0.0, 0.0, 0.0]")
            .replace("position_m = [-0.135, 0.0, 0.1]", "position_m = [0.0, 0.0, 0.0]")
            .replace("direction = [0.0, 0.0, 1.0]", "direction = [0.0, 0.0, 0.0]")
        ),
        "thrusters[0].direction",
        "unit vector",
    ),
    (
        "direction not unit",
        lambda t: t.replace("direction = [1.0, 0.0, 0.0]", "direction = [2.0, 0.0, 0.0]", 1),
        "thrusters[0].direction",
        "unit vector",
    ),
    (
        "bad curve kind",
        lambda t: t.replace('kind = "quadratic"', 'kind = "cubic"'),
        "thrust_curve.kind",
        "not one of",
    ),
    (
        "negative damping",
        lambda t: t.replace("damping_quadratic = [0.2384,", "damping_quadratic = [-0.2384,"),
        "hydrodynamics.damping_quadratic",
        "magnitudes",
    ),
    (
        "short vector",
        lambda t: t.replace("added_mass = [2.7385, 9.003,", "added_mass = [9.003,"),
        "hydrodynamics.added_mass",
        "expected 6 numbers",
    ),
    (
        "both buoyancy keys",
        lambda t: t.replace(
            "weight_minus_buoyancy_n = 76.678",
            "weight_minus_buoyancy_n = 76.678\nbuoyancy_n = 100.0",
        ),
        "hydrostatics.buoyancy_n",
        "exactly one",
    ),
    ("not TOML", lambda t: t + "\n[[[broken", "", "not valid TOML"),
    (
        "position in mm",
        lambda t: t.replace("position_m = [0.145, 0.0, 0.1]", "position_m = [145.0, 0.0, 100.0]"),
        "thrusters[2].position_m",
        "mm",
    ),
]


@pytest.mark.parametrize(
    ("edit", "key", "words"), [c[1:] for c in VEHICLE_CASES], ids=[c[0] for c in VEHICLE_CASES]
)
def test_bad_vehicle_config_names_file_key_problem(
    tmp_path: Path, edit, key: str, words: str
) -> None:
    path = tmp_path / "vehicle.toml"
    path.write_text(edit(THESIS))
    with pytest.raises(ConfigError) as info:
        load_vehicle(path)
    message = str(info.value)
    assert message.startswith(str(path)), message
    assert info.value.key == key, message
    assert words in message, message


def test_thruster_layout_without_force_is_refused(tmp_path: Path) -> None:
    text = "thrusters = []\n" + THESIS[: THESIS.index("[[thrusters]]")]
    path = tmp_path / "no_thrusters.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="cannot produce any force") as info:
        load_vehicle(path)
    assert info.value.key == "thrusters"


SCENARIO = (
    (THESIS_SCENARIOS / "pd_wrench_case2.toml")
    .read_text()
    .replace('vehicle = "../../vehicles/', f'vehicle = "{VEHICLES}/')
)
SCENARIO_CASES = [
    (
        "unknown fidelity",
        lambda t: t.replace('fidelity = "thesis"', 'fidelity = "best"'),
        "fidelity",
    ),
    ("missing vehicle file", lambda t: t.replace("thesis_uuv.toml", "nope.toml"), "vehicle"),
    (
        "rate not a multiple of dt",
        lambda t: t.replace("control_rate_hz = 100.0", "control_rate_hz = 300.0"),
        "control_rate_hz",
    ),
    ("bad gain", lambda t: t.replace("k1 = 9.0", "k1 = -9.0"), "controller.k1"),
    (
        "unknown quantity",
        lambda t: t.replace('quantity = "final_error.eta.x"', 'quantity = "final.x"'),
        "checks[4].quantity",
    ),
    ("typo in controller", lambda t: t.replace("k2 = 6.0", "k2 = 6.0\nkd = 1.0"), "controller.kd"),
    (
        "wrong transport",
        lambda t: 'transport = "carrier-pigeon"\n' + t,
        "transport",
    ),
]


@pytest.mark.parametrize(
    ("edit", "key"), [c[1:] for c in SCENARIO_CASES], ids=[c[0] for c in SCENARIO_CASES]
)
def test_bad_scenario_exits_2_with_one_line(tmp_path: Path, edit, key: str) -> None:
    path = tmp_path / "scenario.toml"
    path.write_text(edit(SCENARIO))
    result = run_cli("run", str(path), "--no-log")
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert str(path) in lines[0] and f": {key}:" in lines[0], lines[0]
    assert "Traceback" not in result.stderr


def test_missing_scenario_file_exits_2(tmp_path: Path) -> None:
    result = run_cli("run", str(tmp_path / "nothing.toml"))
    assert result.returncode == 2
    assert "no such scenario file" in result.stderr and "Traceback" not in result.stderr
