"""Geometric primitives and the contact states of a DLO against one convex obstacle."""

from __future__ import annotations

from enum import Enum


class DloPrimitive(Enum):
    """Primitive of the DLO in contact: its free end or its body."""

    V = "V"  # the free end (the DLO's vertex; the gripped end never touches)
    E = "E"  # any point of the DLO's body (its edge)


class ObstaclePrimitive(Enum):
    """Primitive of a convex polyhedral obstacle in contact."""

    V = "V"  # vertex
    E = "E"  # edge
    F = "F"  # face


class Stability(Enum):
    """Whether a state survives a small gripper motion in any direction (paper section 2.1)."""

    STABLE = "stable"  # stays for any small motion; its own successor when the gripper is still
    UNSTABLE = "unstable"  # left by itself (spontaneous transition)
    EXCLUDED = "excluded"  # degenerate, outside the graph and the tables


class ContactState(Enum):
    """Contact state: the DLO primitive, then the obstacle primitive; N is no contact."""

    N = "N"
    V_F = "V/F"
    V_E = "V/E"
    E_E = "E/E"
    E_F = "E/F"
    E_V = "E/V"
    V_V = "V/V"

    @classmethod
    def of(cls, dlo: DloPrimitive, obstacle: ObstaclePrimitive) -> ContactState:
        """The state of a single contact between these primitives."""
        return cls(f"{dlo.value}/{obstacle.value}")

    @property
    def dlo_primitive(self) -> DloPrimitive | None:
        """The DLO primitive in contact, None for N."""
        return None if self is ContactState.N else DloPrimitive(self.value[0])

    @property
    def obstacle_primitive(self) -> ObstaclePrimitive | None:
        """The obstacle primitive in contact, None for N."""
        return None if self is ContactState.N else ObstaclePrimitive(self.value[2])

    @property
    def stability(self) -> Stability:
        """Stability of the state (contact-model.md, table of states)."""
        return _STABILITY[self]

    @property
    def is_stable(self) -> bool:
        """True for N, V/F, E/E and E/F."""
        return _STABILITY[self] is Stability.STABLE

    def __str__(self) -> str:
        return self.value


_STABILITY = {
    ContactState.N: Stability.STABLE,
    ContactState.V_F: Stability.STABLE,
    ContactState.E_E: Stability.STABLE,
    ContactState.E_F: Stability.STABLE,
    ContactState.V_E: Stability.UNSTABLE,
    ContactState.E_V: Stability.UNSTABLE,
    ContactState.V_V: Stability.EXCLUDED,
}

STABLE_STATES = frozenset(s for s in ContactState if s.is_stable)
