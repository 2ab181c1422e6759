"""Ground truth: which primitives of the DLO and the obstacles touch, and the contact state.

Each MuJoCo contact between the DLO and an obstacle part is classified: the DLO primitive is V
when the contact lies on the free end's cap, else E; the obstacle primitive is given by the
face planes of the convex part the contact point lies on: the nearest plane and every other
within ``PLANE_TOLERANCE_M`` of it (so a contact pressed slightly into a corner still counts).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from dlod.contact import Contact, ContactState, DloPrimitive, state_of
from fakes.plant.obstacles import Obstacle, Part
from fakes.scene import Points

PLANE_TOLERANCE_M = 0.5e-3
"""A contact point this close to a face plane lies on that face: more than MuJoCo's penetration
depth at the plant's contact stiffness, well below the obstacles' smallest dimension."""


@dataclass(frozen=True)
class RawContact:
    """One MuJoCo contact between the DLO and an obstacle part."""

    part: Part
    obstacle: Obstacle
    position_w_m: Points  # (3,)
    element: int  # index of the DLO's capsule element (0 at the gripper)
    depth_m: float  # penetration, > 0 when touching


@dataclass(frozen=True)
class GroundTruth:
    """The contacts at one instant and the contact state they amount to."""

    contacts: frozenset[Contact]

    @property
    def state(self) -> ContactState | None:
        """N, a single contact's state, or None for a double contact."""
        return state_of(self.contacts)

    def text(self) -> str:
        """The contacts as a task names them, ``E/groove.E1 & E/groove.E3``, or ``N``."""
        return " & ".join(sorted(str(c) for c in self.contacts)) or "N"

    def to_dict(self) -> dict[str, object]:
        """``state`` as its name (``"E/E"``, ``"N"``, or ``"double"``) and the contacts."""
        state = self.state
        return {
            "state": state.value if state is not None else "double",
            "contacts": sorted(str(c) for c in self.contacts),
        }


def classify(
    raw: Iterable[RawContact],
    dlo_tip_w_m: Points,
    end_cap_m: float,
    last_element: int,
) -> GroundTruth:
    """Classify every raw contact; contacts of one primitive pair count once.

    One straight element of the DLO touching one obstacle part is one contact, the deepest:
    MuJoCo may report two for it (a 10 mm straight capsule under a face that ends in an edge
    touches both), where the curved DLO it stands for touches in one point. Where the end and
    the body touch the same obstacle primitive, the DLO lies along it up to its end: one
    contact of the body (a wire lying on a face is E/F, not V/F and E/F).
    """
    contacts = set()
    for contact in _deepest_per_element(raw):
        faces = _faces_touched(contact.part, contact.position_w_m)
        kind, label = contact.obstacle.primitive(contact.part, faces)
        at_tip = contact.element == last_element and (
            float(np.linalg.norm(contact.position_w_m - dlo_tip_w_m)) <= end_cap_m
        )
        dlo = DloPrimitive.V if at_tip else DloPrimitive.E
        contacts.add(Contact(dlo, kind, label.lstrip("FEV"), contact.obstacle.name))
    return GroundTruth(frozenset(_body_along_end(contacts)))


def _deepest_per_element(raw: Iterable[RawContact]) -> list[RawContact]:
    deepest: dict[tuple[int, int], RawContact] = {}
    for contact in raw:
        key = (contact.element, id(contact.part))
        if key not in deepest or contact.depth_m > deepest[key].depth_m:
            deepest[key] = contact
    return list(deepest.values())


def _body_along_end(contacts: set[Contact]) -> set[Contact]:
    body = {(c.obstacle, c.label, c.body) for c in contacts if c.dlo is DloPrimitive.E}
    return {
        c for c in contacts if c.dlo is DloPrimitive.E or (c.obstacle, c.label, c.body) not in body
    }


def _faces_touched(part: Part, point_w_m: Points) -> frozenset[int]:
    normals, offsets = part.planes
    distance = normals @ point_w_m - offsets  # <= 0 inside, 0 on a face plane
    nearest = float(distance.max())
    return frozenset(int(f) for f in np.flatnonzero(distance >= nearest - PLANE_TOLERANCE_M))


def changes(states: Sequence[GroundTruth]) -> list[int]:
    """Indices where the set of contacts differs from the one before."""
    return [j for j in range(len(states)) if j == 0 or states[j].contacts != states[j - 1].contacts]
