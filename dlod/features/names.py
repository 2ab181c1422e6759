"""The one registry of feature names: what the control loop, the detectors and tasks call them.

A feature is a scalar signal with a name ``source.symbol``, a unit and a validity per sample.
F/T features are in the sensor frame S, of the tared and filtered wrench (``dlod.features.ft``),
one sample per control tick (100 Hz); vision features are in image pixels, one sample per
camera frame (``dlod.features.stream.vision_values``).

=====================  ======  =============================================================
name                   unit    meaning
=====================  ======  =============================================================
``ft.Fx``              N       force along x of S
``ft.Fy``              N       force along y of S
``ft.Fz``              N       force along z of S
``ft.Mx``              N·m     moment about x of S (the driver's Tx)
``ft.My``              N·m     moment about y of S (the driver's Ty)
``ft.Mz``              N·m     moment about z of S (the driver's Tz)
``ft.F_abs``           N       absolute value of the force vector, |F|
``ft.M_abs``           N·m     absolute value of the moment vector, |M| (the paper's Figure 9)
``vision.l``           px      pixel length of the DLO: sum of the lines between base points
``vision.a``           rad     angle between the line through both end points and image axis u
``vision.p_u``         px      u coordinate of the free (not gripped) end point p
``vision.p_v``         px      v coordinate of the free end point p
``vision.g``           rad     tangent angle at the free end (Table 2's g)
``vision.kappa_max``   1/px    largest curvature over the base points
``vision.kappa_sum``   1/px    sum of the curvatures of the base points
``vision.u``           1/px    Table 2's curvature feature u
``vision.n``           rad     Table 2's end-to-end angle n
=====================  ======  =============================================================

Table 2 (``dlod.contact.signatures.VISION_FEATURES``) names its four features u, p, g, n;
:data:`TABLE_2_FEATURES` gives the stream names of each (p, a point, is two signals).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

from dlod.errors import UnknownFeatureError

Source = Literal["ft", "vision"]


@dataclass(frozen=True, slots=True)
class FeatureSpec:
    """A feature's name, unit and meaning; ``symbol`` is the name without its source."""

    name: str
    unit: str
    description: str

    @property
    def source(self) -> Source:
        """``ft`` or ``vision``."""
        return "ft" if self.name.startswith("ft.") else "vision"

    @property
    def symbol(self) -> str:
        """The name without the source: ``M_abs`` for ``ft.M_abs``."""
        return self.name.partition(".")[2]


def _specs(*rows: tuple[str, str, str]) -> Mapping[str, FeatureSpec]:
    return MappingProxyType({name: FeatureSpec(name, unit, text) for name, unit, text in rows})


FEATURES: Mapping[str, FeatureSpec] = _specs(
    ("ft.Fx", "N", "force along x of S"),
    ("ft.Fy", "N", "force along y of S"),
    ("ft.Fz", "N", "force along z of S"),
    ("ft.Mx", "N·m", "moment about x of S (the driver's Tx)"),
    ("ft.My", "N·m", "moment about y of S (the driver's Ty)"),
    ("ft.Mz", "N·m", "moment about z of S (the driver's Tz)"),
    ("ft.F_abs", "N", "absolute value of the force vector, |F|"),
    ("ft.M_abs", "N·m", "absolute value of the moment vector, |M| (the paper's Figure 9)"),
    ("vision.l", "px", "pixel length of the DLO: sum of the lines between base points"),
    ("vision.a", "rad", "angle between the line through both end points and image axis u"),
    ("vision.p_u", "px", "u coordinate of the free (not gripped) end point p"),
    ("vision.p_v", "px", "v coordinate of the free end point p"),
    ("vision.g", "rad", "tangent angle at the free end (Table 2's g)"),
    ("vision.kappa_max", "1/px", "largest curvature over the base points"),
    ("vision.kappa_sum", "1/px", "sum of the curvatures of the base points"),
    ("vision.u", "1/px", "Table 2's curvature feature u"),
    ("vision.n", "rad", "Table 2's end-to-end angle n"),
)
"""Every feature, in the order of the table above."""

FT_COMPONENTS = ("ft.Fx", "ft.Fy", "ft.Fz", "ft.Mx", "ft.My", "ft.Mz")
"""The six wrench components in the driver's order (Fx, Fy, Fz, Tx, Ty, Tz)."""
FT_FEATURES = (*FT_COMPONENTS, "ft.F_abs", "ft.M_abs")
VISION_NAMES = tuple(name for name in FEATURES if name.startswith("vision."))

TABLE_2_FEATURES: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {"u": ("vision.u",), "p": ("vision.p_u", "vision.p_v"), "g": ("vision.g",), "n": ("vision.n",)}
)
"""The stream names of each of Table 2's features."""


def feature_spec(name: str) -> FeatureSpec:
    """The spec of ``name``.

    :raises ~dlod.errors.UnknownFeatureError: no feature has that name.
    """
    try:
        return FEATURES[name]
    except KeyError:
        raise UnknownFeatureError(name, FEATURES) from None
