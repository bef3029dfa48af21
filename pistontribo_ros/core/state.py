"""Typed records exchanged between the dynamics, the lubrication solver and the nodes.

Sign conventions (used everywhere in the package, derived in ``dynamics.py``):

* ``x`` is the axial coordinate of the piston, positive towards the cylinder head; the axial
  piston velocity ``x_dot`` is positive on the up-stroke.
* ``z`` is lateral, positive towards the **major thrust side** (the side the connecting rod
  pushes the piston against during the expansion stroke).  The gudgeon pin is offset by
  ``C_p`` towards +z.
* ``e_t`` / ``e_b`` are the lateral displacements (+z) of the top and the bottom of the
  modelled piston length ``p_l`` (eq. 11-12 of the seed paper); the tilt is
  ``beta = (e_t - e_b) / p_l`` (positive: top towards the major thrust side).
* Forces on the piston are positive along +z; moments about the gudgeon-pin axis are
  positive in the sense that increases ``beta``.
* A film on the major side pushes the piston towards -z, a film on the minor side towards
  +z.  ``SideReaction.load_N`` is always the magnitude of the pressure integral (eq. 21,
  >= 0); ``force_z_N`` carries the sign.
"""

from __future__ import annotations

from dataclasses import dataclass, field

SIDES = ("major", "minor")


def side_sign(side: str) -> float:
    """+1 for the major thrust side (at +z), -1 for the minor side."""
    if side == "major":
        return 1.0
    if side == "minor":
        return -1.0
    raise ValueError(f"side: must be 'major' or 'minor', got {side!r}")


@dataclass(frozen=True)
class PistonState:
    """Kinematic + secondary-motion state handed to a lubrication solve (SI units).

    ``gas_pressure_Pa`` is the cylinder pressure (absolute) at this instant; the ring model
    needs it for the gas load behind the compression ring.
    """

    time_s: float
    crank_angle_rad: float  # 0 at firing TDC, increasing with time
    x_dot_m_s: float  # axial piston velocity (+ towards head)
    e_t_m: float
    e_b_m: float
    e_t_dot_m_s: float
    e_b_dot_m_s: float
    gas_pressure_Pa: float = 0.0


@dataclass(frozen=True)
class SideReaction:
    """What the films of one thrust side give back to the dynamics.

    ``force_z_N`` and ``moment_Nm`` are the loads that act on the **piston** (i.e. what the
    secondary dynamics receives).  With floating rings (the default) they include the skirt
    film only, plus the groove friction of the rings; ``load_N`` is the pressure integral of
    the whole side (skirt + rings), reported for comparison with the paper's figures.
    """

    side: str
    force_z_N: float
    moment_Nm: float
    friction_N: float  # axial viscous friction force on the piston (+x), all contacts
    load_N: float  # |integral of p dA| over the whole side (eq. 21)
    skirt_load_N: float = 0.0
    min_film_m: float = float("nan")
    converged: bool = True
    iterations: int = 0
    extras: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Reaction:
    """Sum over both sides of what acts on the piston (input of eq. 10)."""

    force_z_N: float
    moment_Nm: float
    friction_N: float = 0.0

    @staticmethod
    def from_sides(sides) -> "Reaction":
        return Reaction(
            force_z_N=float(sum(s.force_z_N for s in sides)),
            moment_Nm=float(sum(s.moment_Nm for s in sides)),
            friction_N=float(sum(s.friction_N for s in sides)),
        )
