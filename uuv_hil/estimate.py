"""First-guess hydrodynamic coefficients of a box-shaped vehicle (thesis 5.1.2).

A vehicle of length L (x), beam B (y) and height H (z), in SI units, is treated as a
rectangular prism with its origin at the centre (thesis 5.1.1). Added mass comes from strip
theory with rectangular sections (eq. 5.6-5.12), quadratic damping from the drag law
f(U) = -1/2 rho C_D A U|U| (eq. 4.42) on each projected face (eq. 5.22-5.29). Results use
Fossen's SNAME notation and sign (X_udot < 0, X_u|u| < 0); the vehicle config wants the
magnitudes, which `hydrodynamics_block` writes. docs/parameter-estimation.md compares these
formulas with the thesis's own numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# Range of b/a over which the thesis's straight-line fit (eq. 5.12) reads its Figure 5.1.
FIT_MAX_B_OVER_A = 5.0

# Every 2-D section the strip integrals of eq. 5.6-5.11 use, as A_ii^(2D)(plane):
# (index into (L, B, H) of the side across the motion = 2a, of the side along it = 2b).
_SECTION_SIDES: dict[str, tuple[int, int]] = {
    "a11_xy": (1, 0),  # A_11(x, y): surge of an x-y section (strips along z): 2a = B, 2b = L
    "a11_xz": (2, 0),  # A_11(x, z): surge of an x-z section (strips along y): 2a = H, 2b = L
    "a22_xy": (0, 1),  # A_22(x, y): sway of an x-y section (strips along z): 2a = L, 2b = B
    "a22_yz": (2, 1),  # A_22(y, z): sway of a y-z section (strips along x): 2a = H, 2b = B
    "a33_xz": (0, 2),  # A_33(x, z): heave of an x-z section (strips along y): 2a = L, 2b = H
    "a33_yz": (1, 2),  # A_33(y, z): heave of a y-z section (strips along x): 2a = B, 2b = H
}


@dataclass(frozen=True)
class SectionCoefficients:
    """2-D added mass A_ii^(2D) (kg/m) of each section plane the strip integrals need."""

    a11_xy: float
    a11_xz: float
    a22_xy: float
    a22_yz: float
    a33_xz: float
    a33_yz: float


def added_mass_2d(a: float, b: float, rho: float) -> float:
    """2-D added mass of a rectangle moving in its plane, thesis eq. 5.12 (kg/m).

    A_ii^(2D) = (4 b/a + 25)/20 * rho * pi * a^2, with a the half-side across the motion and
    b the half-side along it (b/a -> 0 is a flat plate moving broadside). The thesis fits
    its Figure 5.1 by this straight line for 0 < b/a < 5; outside that it is extrapolated.
    """
    return (4.0 * b / a + 25.0) / 20.0 * rho * math.pi * a**2


def section_aspect_ratios(length: float, beam: float, height: float) -> dict[str, float]:
    """b/a of every section in `SectionCoefficients`, to check against eq. 5.12's range."""
    sides = (length, beam, height)
    return {name: sides[j] / sides[i] for name, (i, j) in _SECTION_SIDES.items()}


def box_sections(length: float, beam: float, height: float, rho: float) -> SectionCoefficients:
    """Eq. 5.12 for every section plane of an L x B x H box in fluid of density rho."""
    sides = (length, beam, height)
    return SectionCoefficients(
        **{
            name: added_mass_2d(sides[i] / 2.0, sides[j] / 2.0, rho)
            for name, (i, j) in _SECTION_SIDES.items()
        }
    )


def strip_added_mass(
    length: float, beam: float, height: float, s: SectionCoefficients
) -> tuple[float, ...]:
    """Strip integrals eq. 5.6-5.11 for constant sections: (X_udot, ..., N_rdot), SI, < 0.

    Y_vdot = -A_22(y,z) L and Z_wdot = -A_33(y,z) L (eq. 5.7-5.8); the rotational terms
    weight the strips by the squared lever arm, e.g. K_pdot = -A_33(x,z) B^3/12
    - A_22(x,y) H^3/12 (eq. 5.9-5.11). Eq. 5.6 as printed integrates y-z sections, which do
    not move in their own plane in surge, so X_udot integrates the surge sections that eq.
    5.10-5.11 already use, across the longer transverse side: -A_11(x,z) B when B >= H, else
    -A_11(x,y) H (the two agree when B = H).
    """
    L, B, H = length, beam, height
    X_udot = -(s.a11_xz * B if B >= H else s.a11_xy * H)
    Y_vdot = -s.a22_yz * L
    Z_wdot = -s.a33_yz * L
    K_pdot = -(s.a33_xz * B**3 + s.a22_xy * H**3) / 12.0
    M_qdot = -(s.a33_yz * L**3 + s.a11_xy * H**3) / 12.0
    N_rdot = -(s.a11_xz * B**3 + s.a22_yz * L**3) / 12.0
    return (X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot)


def quadratic_damping(
    length: float, beam: float, height: float, rho: float, cd: float
) -> tuple[float, ...]:
    """(X_u|u|, Y_v|v|, Z_w|w|, K_p|p|, M_q|q|, N_r|r|) of a box, SI (kg/m, kg m^2), < 0.

    Translation, eq. 5.22: X_u|u| = -1/2 rho C_D A with A the face across the motion
    (B H, L H, L B). Rotation, eq. 5.26: a strip of projected area h dx at lever arm x moves
    at U = r x, so N_r|r| = -1/2 rho C_D h * integral of |x|^3 dx over [-l/2, l/2]
    = -rho C_D h l^4 / 64. Summed over the two projected faces that a rotation sweeps:
    K_p|p| = -rho C_D L (B^4 + H^4)/64, M_q|q| = -rho C_D B (L^4 + H^4)/64,
    N_r|r| = -rho C_D H (L^4 + B^4)/64.
    """
    L, B, H = length, beam, height
    half, strip = 0.5 * rho * cd, rho * cd / 64.0
    return (
        -half * B * H,
        -half * L * H,
        -half * L * B,
        -strip * L * (B**4 + H**4),
        -strip * B * (L**4 + H**4),
        -strip * H * (L**4 + B**4),
    )


def _toml_list(values: tuple[float, ...] | list[float]) -> str:
    """A TOML array of floats, six significant digits (always with a '.' or exponent)."""
    items = []
    for v in values:
        text = f"{v:.6g}"
        items.append(text if any(c in text for c in ".en") else text + ".0")
    return "[" + ", ".join(items) + "]"


def hydrodynamics_block(
    length: float,
    beam: float,
    height: float,
    rho: float = 1000.0,
    cd: float = 1.0,
    mass: float | None = None,
) -> str:
    """A `[hydrodynamics]` table for a vehicle config: positive magnitudes, SI, sourced.

    With `mass`, surge added mass is the thesis's rule of thumb X_udot = -0.1 m (eq. 5.16)
    instead of the strip value. Sections outside eq. 5.12's fitted range get a warning line.
    """
    added = [
        -v for v in strip_added_mass(length, beam, height, box_sections(length, beam, height, rho))
    ]
    surge = (
        "X_udot = -A_11(x,z) B, surge sections in strips along y"
        if beam >= height
        else "X_udot = -A_11(x,y) H, surge sections in strips along z"
    )
    if mass is not None:
        added[0] = 0.1 * mass
        surge = f"X_udot = -0.1 m with m = {mass:g} kg (thesis rule of thumb, eq. 5.16)"
    ratios = section_aspect_ratios(length, beam, height)
    outside = [
        f"A_{name[1:3]}({name[4]},{name[5]}) b/a = {r:.3g}"
        for name, r in ratios.items()
        if r > FIT_MAX_B_OVER_A
    ]
    damping = [-v for v in quadratic_damping(length, beam, height, rho, cd)]
    lines = [
        "[hydrodynamics]",
        f"# uuv-hil estimate: box L = {length:g} m, B = {beam:g} m, H = {height:g} m, "
        f"rho = {rho:g} kg/m^3, C_D = {cd:g}",
        "# Positive magnitudes: -X_udot, -Y_vdot, -Z_wdot, -K_pdot, -M_qdot, -N_rdot (kg, kg m^2)",
        "# Strip theory with rectangular sections, 2-D added mass by eq. 5.12, integrals eq. "
        "5.7-5.11;",
        f"# {surge}",
    ]
    if outside:
        lines.append(
            f"# warning: eq. 5.12 extrapolated beyond b/a = {FIT_MAX_B_OVER_A:g}: "
            + ", ".join(outside)
        )
    else:
        lines.append(f"# every section has b/a <= {FIT_MAX_B_OVER_A:g}, inside eq. 5.12's range")
    lines += [
        f"added_mass = {_toml_list(added)}",
        "damping_linear = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # assumed zero (thesis 5.1.2)",
        "# eq. 5.22 per axis with A = B H, L H, L B (kg/m); rotation by the strip integral",
        "# eq. 5.26 over both faces each rotation sweeps, rho C_D l^4 h / 64 per face (kg m^2)",
        f"damping_quadratic = {_toml_list(damping)}",
    ]
    return "\n".join(lines) + "\n"
