"""The paper's three DLOs (section 5.2) with real dimensions and textbook material data.

Values and sources:

- Polyurethane pneumatic hose, 6 mm outer / 4 mm inner diameter, 300 mm long. Tubing grade
  polyether PU of about 95 Shore A: Young's modulus 40 MPa (datasheets give 25-60 MPa),
  density 1200 kg/m^3, Poisson's ratio 0.48.
- Spring-steel (music) wire, 1 mm diameter, 300 mm long (the paper gives no length): E = 206 GPa,
  density 7850 kg/m^3, Poisson's ratio 0.3 (ASTM A228).
- Spring-steel ruler, 500 mm x 18 mm x 0.5 mm: the same steel, a box section that bends easily
  across its 0.5 mm thickness.

Damping is given as the damping ratio of the first cantilever mode and turned into MuJoCo's
Rayleigh coefficient (``rod_damping_s``): 5 % for the hose (polyurethane has a loss factor of
about 0.1), 1 % for the steels (little internal loss; air and the clamp do the rest), so steel
rings for seconds after a release and the hose for a fraction of one.

MuJoCo's 1-D flex has a solid circular or a box section. A hollow hose bends with
I = pi (r_o^4 - r_i^4) / 4; modelled as a solid rod of the outer radius it gets the Young's
modulus scaled by (1 - (r_i / r_o)^4), which gives the same bending (and torsional) stiffness,
while its mass stays that of the real tube.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum


class Section(Enum):
    """Cross-section of a DLO as MuJoCo models it."""

    CIRCLE = "circle"
    BOX = "box"


@dataclass(frozen=True)
class Material:
    """A DLO: its geometry and material, and what MuJoCo needs to model it."""

    name: str
    length_m: float
    section: Section
    outer_radius_m: float  # circle: outer radius; box: half the thickness (the minor half-size)
    inner_radius_m: float  # circle only: 0 for a solid wire
    half_width_m: float  # box only: half the width; 0 for circles
    young_pa: float
    density_kg_m3: float
    poisson: float
    damping_ratio: float  # of the first cantilever mode
    points: int  # flexcomp points, 10 mm apart (longer box elements make the ruler chatter)

    @property
    def area_m2(self) -> float:
        """Cross-section area of the material (not of the hollow)."""
        if self.section is Section.BOX:
            return 4 * self.half_width_m * self.outer_radius_m
        return math.pi * (self.outer_radius_m**2 - self.inner_radius_m**2)

    @property
    def mass_kg(self) -> float:
        """Mass of the whole DLO."""
        return self.density_kg_m3 * self.area_m2 * self.length_m

    @property
    def bending_stiffness_nm2(self) -> float:
        """E I about the soft axis, N m^2."""
        if self.section is Section.BOX:
            width, thickness = 2 * self.half_width_m, 2 * self.outer_radius_m
            return self.young_pa * width * thickness**3 / 12
        return self.young_pa * math.pi * (self.outer_radius_m**4 - self.inner_radius_m**4) / 4

    @property
    def first_mode_rad_s(self) -> float:
        """Angular frequency of the first bending mode of the DLO clamped at one end."""
        per_length = self.density_kg_m3 * self.area_m2
        return 1.8751**2 * math.sqrt(self.bending_stiffness_nm2 / (per_length * self.length_m**4))

    @property
    def rod_damping_s(self) -> float:
        """MuJoCo's Rayleigh damping coefficient that gives ``damping_ratio`` at the first mode."""
        return 2 * self.damping_ratio / self.first_mode_rad_s

    @property
    def model_young_pa(self) -> float:
        """Young's modulus for MuJoCo's solid section: scaled for a hollow tube."""
        if self.section is Section.BOX or self.inner_radius_m == 0:
            return self.young_pa
        return self.young_pa * (1 - (self.inner_radius_m / self.outer_radius_m) ** 4)


HOSE = Material(
    name="hose",
    length_m=0.300,
    section=Section.CIRCLE,
    outer_radius_m=0.003,
    inner_radius_m=0.002,
    half_width_m=0.0,
    young_pa=40e6,
    density_kg_m3=1200.0,
    poisson=0.48,
    damping_ratio=0.05,
    points=31,
)
WIRE = Material(
    name="wire",
    length_m=0.300,
    section=Section.CIRCLE,
    outer_radius_m=0.0005,
    inner_radius_m=0.0,
    half_width_m=0.0,
    young_pa=206e9,
    density_kg_m3=7850.0,
    poisson=0.3,
    damping_ratio=0.01,
    points=31,
)
RULER = Material(
    name="ruler",
    length_m=0.500,
    section=Section.BOX,
    outer_radius_m=0.00025,
    inner_radius_m=0.0,
    half_width_m=0.009,
    young_pa=206e9,
    density_kg_m3=7850.0,
    poisson=0.3,
    damping_ratio=0.01,
    points=51,
)
MATERIALS = {m.name: m for m in (HOSE, WIRE, RULER)}
