"""`uuv-hil estimate`: added mass and damping of a box-shaped vehicle from its main dimensions.

Prints a `[hydrodynamics]` table ready to paste into a vehicle config (thesis 5.1.2 methods,
uuv_hil/estimate.py). Numbers are read as text and checked here, so that a bad value gives
one line and exit code 2 through ConfigError.
"""

from __future__ import annotations

import argparse

from firmware_stub.config import ConfigError
from uuv_hil.estimate import hydrodynamics_block

# Option -> (plausible range, what to say when outside it).
_LIMITS: dict[str, tuple[float, float, str]] = {
    "--length": (1e-3, 100.0, "metres; is it in mm?"),
    "--beam": (1e-3, 100.0, "metres; is it in mm?"),
    "--height": (1e-3, 100.0, "metres; is it in mm?"),
    "--rho": (500.0, 2000.0, "kg/m^3; water is 997-1028, the thesis's 1e-6 is kg/mm^3"),
    "--cd": (1e-4, 10.0, "dimensionless; a bluff box is about 1"),
    "--mass": (1e-3, 1e5, "kg"),
}


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "estimate",
        help="estimate added mass and quadratic damping of a box-shaped vehicle",
        description="Estimate the hydrodynamic coefficients of a vehicle approximated as a "
        "rectangular box (thesis 5.1.2): added mass by strip theory with rectangular "
        "sections (eq. 5.6-5.12), quadratic damping by the drag law on each face "
        "(eq. 5.22-5.29). Prints a [hydrodynamics] table for a vehicle config "
        "(positive magnitudes, SI). See docs/parameter-estimation.md. Exit code 2 for "
        "bad input.",
    )
    p.add_argument("--length", required=True, metavar="L", help="length along body x, m")
    p.add_argument("--beam", required=True, metavar="B", help="beam (width) along body y, m")
    p.add_argument("--height", required=True, metavar="H", help="height along body z, m")
    p.add_argument(
        "--rho", default="1000", metavar="RHO", help="fluid density, kg/m^3 (default 1000)"
    )
    p.add_argument(
        "--cd",
        default="1.0",
        metavar="CD",
        help="drag coefficient C_D of every face (default 1.0, a flat-faced bluff body)",
    )
    p.add_argument(
        "--mass",
        metavar="M",
        help="vehicle mass, kg: if given, surge added mass is the thesis's rule of thumb "
        "-X_udot = 0.1 M (eq. 5.16) instead of the strip-theory value",
    )
    p.set_defaults(func=main)


def checked(option: str, text: str) -> float:
    """The option's value as a float inside its plausible range, else ConfigError."""
    low, high, unit = _LIMITS[option]
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(option, "", f"expected a number ({unit}), got {text!r}") from None
    if not low <= value <= high:  # also catches nan and inf
        raise ConfigError(option, "", f"{text} is outside {low:g} .. {high:g} ({unit})")
    return value


def main(args: argparse.Namespace) -> int:
    block = hydrodynamics_block(
        length=checked("--length", args.length),
        beam=checked("--beam", args.beam),
        height=checked("--height", args.height),
        rho=checked("--rho", args.rho),
        cd=checked("--cd", args.cd),
        mass=None if args.mass is None else checked("--mass", args.mass),
    )
    print(block, end="")
    return 0
