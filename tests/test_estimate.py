"""`uuv-hil estimate` and uuv_hil/estimate.py: the formulas against hand-computed values, the
thesis's numbers where they follow from its formulas (docs/parameter-estimation.md), and the
CLI's output (valid TOML that loads as a vehicle config) and errors (one line, exit 2).

Tolerances: hand-computed values to 1e-9 relative (same arithmetic, other order); thesis
numbers to the digits the thesis prints (stated per test).
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from firmware_stub.vehicle import load_vehicle
from uuv_hil.cli import main
from uuv_hil.estimate import (
    SectionCoefficients,
    added_mass_2d,
    box_sections,
    hydrodynamics_block,
    quadratic_damping,
    section_aspect_ratios,
    strip_added_mass,
)

THESIS_TOML = Path(__file__).resolve().parents[1] / "configs" / "vehicles" / "thesis_uuv.toml"
RHO = 1000.0
# A box with three different sides, so that a swapped axis changes every result.
L, B, H = 2.0, 1.0, 0.5
# Main dimensions backed out of thesis eq. 5.19-5.21 (docs/parameter-estimation.md), m.
THESIS_L, THESIS_B, THESIS_H = 0.410, 0.39854, 0.120


def plate(c: float, a: float) -> float:
    """C rho pi a^2: eq. 5.12 written out with C = (4 b/a + 25)/20 worked by hand."""
    return c * RHO * math.pi * a**2


def test_added_mass_2d_by_hand() -> None:
    # a = 0.25, b = 0.5: b/a = 2, C = (8 + 25)/20 = 1.65
    assert added_mass_2d(0.25, 0.5, RHO) == pytest.approx(plate(1.65, 0.25), rel=1e-12)
    # The fit's intercept: a flat plate (b -> 0) gets C = 25/20 = 1.25
    assert added_mass_2d(1.0, 0.0, RHO) == pytest.approx(plate(1.25, 1.0), rel=1e-12)


def test_box_sections_use_the_side_across_the_motion_as_2a() -> None:
    s = box_sections(L, B, H, RHO)
    expected = {
        "a11_xy": plate(1.65, 0.5),  # 2a = B, 2b = L: b/a = 2
        "a11_xz": plate(2.05, 0.25),  # 2a = H, 2b = L: b/a = 4
        "a22_xy": plate(1.35, 1.0),  # 2a = L, 2b = B: b/a = 0.5
        "a22_yz": plate(1.65, 0.25),  # 2a = H, 2b = B: b/a = 2
        "a33_xz": plate(1.30, 1.0),  # 2a = L, 2b = H: b/a = 0.25
        "a33_yz": plate(1.35, 0.5),  # 2a = B, 2b = H: b/a = 0.5
    }
    for name, value in expected.items():
        assert getattr(s, name) == pytest.approx(value, rel=1e-12), name
    assert section_aspect_ratios(L, B, H) == pytest.approx(
        {"a11_xy": 2.0, "a11_xz": 4.0, "a22_xy": 0.5, "a22_yz": 2.0, "a33_xz": 0.25, "a33_yz": 0.5}
    )


def test_strip_added_mass_by_hand() -> None:
    s = box_sections(L, B, H, RHO)
    expected = (
        -plate(2.05, 0.25) * B,  # B >= H: surge strips along y
        -plate(1.65, 0.25) * L,  # eq. 5.7
        -plate(1.35, 0.5) * L,  # eq. 5.8
        -(plate(1.30, 1.0) * B**3 + plate(1.35, 1.0) * H**3) / 12,  # eq. 5.9
        -(plate(1.35, 0.5) * L**3 + plate(1.65, 0.5) * H**3) / 12,  # eq. 5.10
        -(plate(2.05, 0.25) * B**3 + plate(1.65, 0.25) * L**3) / 12,  # eq. 5.11
    )
    assert strip_added_mass(L, B, H, s) == pytest.approx(expected, rel=1e-9)


def test_surge_strips_run_along_the_longer_transverse_side() -> None:
    tall = strip_added_mass(L, H, B, box_sections(L, H, B, RHO))  # beam 0.5 < height 1
    assert tall[0] == pytest.approx(-plate(2.05, 0.25) * 1.0, rel=1e-9)  # A_11(x,y) H
    square = box_sections(L, B, B, RHO)
    assert square.a11_xz * B == pytest.approx(square.a11_xy * B, rel=1e-12)  # B = H: no jump


def test_quadratic_damping_by_hand() -> None:
    # 1/2 rho C_D = 500 kg/m^3; rho C_D / 64 = 15.625 kg/m^3
    expected = (
        -500 * B * H,
        -500 * L * H,
        -500 * L * B,
        -15.625 * L * (B**4 + H**4),
        -15.625 * B * (L**4 + H**4),
        -15.625 * H * (L**4 + B**4),
    )
    assert quadratic_damping(L, B, H, RHO, 1.0) == pytest.approx(expected, rel=1e-12)
    assert expected[3:] == pytest.approx((-33.203125, -250.9765625, -132.8125), rel=1e-12)


def test_rotational_damping_is_the_strip_integral() -> None:
    """Eq. 5.26 done by quadrature: moment of 1/2 rho C_D h dx (r x)^2 about z, both faces."""
    cd = 0.8
    x = np.linspace(-L / 2, L / 2, 200_001)
    y = np.linspace(-B / 2, B / 2, 200_001)
    side = np.trapezoid(0.5 * RHO * cd * H * np.abs(x) ** 3, x)  # faces L x H, lever x
    ends = np.trapezoid(0.5 * RHO * cd * H * np.abs(y) ** 3, y)  # faces B x H, lever y
    assert quadratic_damping(L, B, H, RHO, cd)[5] == pytest.approx(-(side + ends), rel=1e-8)


THESIS_2D = SectionCoefficients(21.65, 21.65, 22.59, 22.59, 178.11, 178.11)  # 5.13-5.15, kg/m


def test_thesis_rotational_added_mass_follows_from_eq_5_9_to_5_11() -> None:
    """The thesis's 2-D values, one per axis for every section, with the backed-out L, B, H
    give 5.19-5.21 to their printed 10 digits (these three fixed L, B, H; the round
    L = 410 mm and H = 120 mm are the evidence)."""
    thesis = (-0.9428092557, -1.026077543, -0.2439506985)
    rotational = strip_added_mass(THESIS_L, THESIS_B, THESIS_H, THESIS_2D)[3:]
    assert rotational == pytest.approx(thesis, rel=1e-8)


def test_thesis_sway_and_heave_do_not_follow_from_eq_5_7_and_5_8() -> None:
    """Evidence for the docs: eq. 5.7-5.8 integrate over L; 5.17 and 5.18 are A_22 B, A_33 H."""
    _, Y_vdot, Z_wdot, *_ = strip_added_mass(THESIS_L, THESIS_B, THESIS_H, THESIS_2D)
    over_length = (-9.2619, -73.0251)
    assert (Y_vdot, Z_wdot) == pytest.approx(over_length, rel=1e-4)
    over_beam_and_height = (-THESIS_2D.a22_yz * THESIS_B, -THESIS_2D.a33_yz * THESIS_H)
    thesis = (-9.003, -21.373)
    assert over_beam_and_height == pytest.approx(thesis, abs=5e-4)


def test_thesis_values_that_follow_from_the_formulas() -> None:
    # b/a of every section of the thesis box lies inside the fit's range (thesis 5.1.2)
    assert all(0 < r <= 5 for r in section_aspect_ratios(THESIS_L, THESIS_B, THESIS_H).values())
    # 5.13, 0.02165 kg/mm, is eq. 5.12 with a = H/2, b = B/2: our sway section A_22(y,z)
    s = box_sections(THESIS_L, THESIS_B, THESIS_H, RHO)
    assert s.a22_yz == pytest.approx(21.65, abs=5e-3)
    # 5.23, 0.2384 kg/m: eq. 5.22 with A = B H and rho C_D = 997 * 0.01 (4 digits)
    assert -quadratic_damping(THESIS_L, THESIS_B, THESIS_H, 997.0, 0.01)[0] == pytest.approx(
        0.2384, abs=5e-5
    )
    # 5.16: the rule of thumb, -0.1 m with m = 27.385 kg
    block = tomllib.loads(hydrodynamics_block(THESIS_L, THESIS_B, THESIS_H, mass=27.385))
    assert block["hydrodynamics"]["added_mass"][0] == pytest.approx(2.7385, rel=1e-12)


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(["estimate", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_block_loads_with_the_rest_of_the_thesis_config(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    dims = ("--length", "0.41", "--beam", "0.39854", "--height", "0.12")
    code, out, err = run_cli(capsys, *dims, "--rho", "1025", "--cd", "1.1")
    assert (code, err) == (0, "")
    hydro = tomllib.loads(out)["hydrodynamics"]
    rest = THESIS_TOML.read_text()
    merged, count = re.subn(r"^\[hydrodynamics\]\n.*?(?=^\[)", out + "\n", rest, flags=re.S | re.M)
    assert count == 1
    config = tmp_path / "estimated.toml"
    config.write_text(merged)
    vehicle = load_vehicle(config)
    added = [
        -v for v in strip_added_mass(0.41, 0.39854, 0.12, box_sections(0.41, 0.39854, 0.12, 1025))
    ]
    damping = [-v for v in quadratic_damping(0.41, 0.39854, 0.12, 1025.0, 1.1)]
    assert vehicle.added_mass == pytest.approx(added, rel=1e-5)  # 6 significant digits printed
    assert vehicle.damping_quadratic == pytest.approx(damping, rel=1e-5)
    assert vehicle.damping_linear.tolist() == [0.0] * 6
    assert hydro["added_mass"] == pytest.approx(vehicle.added_mass.tolist())


def test_cli_warns_when_eq_5_12_is_extrapolated(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli(capsys, "--length", "1.2", "--beam", "0.2", "--height", "0.15")
    assert code == 0
    assert "warning: eq. 5.12 extrapolated" in out
    assert "A_11(x,z) b/a = 8" in out
    hydro = tomllib.loads(out)["hydrodynamics"]
    assert hydro["damping_quadratic"][:3] == [15.0, 90.0, 120.0]  # 1/2 rho C_D B H, L H, L B
    assert all(type(v) is float for values in hydro.values() for v in values)


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--length", "-0.4"),
        ("--length", "410"),  # millimetres
        ("--beam", "abc"),
        ("--height", "inf"),
        ("--rho", "1e-6"),  # the thesis's kg/mm^3
        ("--cd", "0"),
        ("--mass", "nan"),
    ],
)
def test_cli_bad_value_is_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str], option: str, value: str
) -> None:
    args = {"--length": "0.41", "--beam": "0.4", "--height": "0.12", option: value}
    code, out, err = run_cli(capsys, *[item for pair in args.items() for item in pair])
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith(f"uuv-hil estimate: error: {option}: ")


def test_cli_help_explains_every_option(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["estimate", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for option in ("--length", "--beam", "--height", "--rho", "--cd", "--mass"):
        assert option in out
    assert "kg/m^3" in out and "eq. 5.16" in out
