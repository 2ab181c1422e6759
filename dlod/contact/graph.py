"""The contact state transition graph (paper Figure 2, reconstructed in contact-model.md)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import Enum
from itertools import pairwise

from dlod.contact.states import STABLE_STATES, ContactState

S = ContactState

# Initiated by a gripper motion and undone by the reverse motion.
_INITIATED_BOTH_WAYS = (
    (S.N, S.V_F),
    (S.N, S.E_E),
    (S.N, S.E_F),
    (S.V_F, S.E_F),
    (S.E_E, S.E_F),
)
# Initiated into an unstable state; the way back is spontaneous (below), not a motion.
_INITIATED_ONE_WAY = (
    (S.V_F, S.V_E),
    (S.E_E, S.V_E),
    (S.E_E, S.E_V),
    (S.E_F, S.E_V),
)
# An unstable state leaves by itself to one of several stable successors.
_SPONTANEOUS = (
    (S.V_E, S.N),
    (S.V_E, S.V_F),
    (S.V_E, S.E_E),
    (S.E_V, S.N),
    (S.E_V, S.E_E),
    (S.E_V, S.E_F),
)


class TransitionKind(Enum):
    """How a transition happens."""

    INITIATED = "initiated"  # caused by a gripper motion (plain arrows, and the self loops)
    SPONTANEOUS = "spontaneous"  # out of an unstable state by itself (dashed arrows)


@dataclass(frozen=True, slots=True)
class Transition:
    """One edge of the graph; a self loop when source is target."""

    source: ContactState
    target: ContactState
    kind: TransitionKind

    def __str__(self) -> str:
        arrow = "->" if self.kind is TransitionKind.INITIATED else "~>"
        return f"{self.source} {arrow} {self.target}"


class TransitionGraph:
    """Contact states as nodes, transitions as edges, with the queries of section 2.2."""

    def __init__(self, transitions: Iterable[Transition]) -> None:
        self._edges: dict[tuple[ContactState, ContactState], Transition] = {}
        for transition in transitions:
            key = (transition.source, transition.target)
            if key in self._edges:
                raise ValueError(f"duplicate transition {transition}")
            self._edges[key] = transition

    @classmethod
    def from_paper(cls) -> TransitionGraph:
        """The graph of contact-model.md: initiated, spontaneous and self-loop edges."""
        initiated = [*_INITIATED_ONE_WAY]
        for a, b in _INITIATED_BOTH_WAYS:
            initiated += [(a, b), (b, a)]
        initiated += [(s, s) for s in ContactState if s in STABLE_STATES]
        return cls(
            [Transition(a, b, TransitionKind.INITIATED) for a, b in initiated]
            + [Transition(a, b, TransitionKind.SPONTANEOUS) for a, b in _SPONTANEOUS]
        )

    @property
    def transitions(self) -> tuple[Transition, ...]:
        """All edges, self loops included."""
        return tuple(self._edges.values())

    @property
    def states(self) -> frozenset[ContactState]:
        """The states that take part in at least one transition (V/V does not)."""
        return frozenset(s for edge in self._edges for s in edge)

    def transition(self, source: ContactState, target: ContactState) -> Transition | None:
        """The edge from source to target, or None."""
        return self._edges.get((source, target))

    def successors(
        self, state: ContactState, kind: TransitionKind | None = None
    ) -> frozenset[ContactState]:
        """States reachable in one transition (of the given kind), state itself if stable."""
        return frozenset(
            t.target
            for t in self._edges.values()
            if t.source is state and (kind is None or t.kind is kind)
        )

    def predecessors(self, state: ContactState) -> frozenset[ContactState]:
        """States from which one transition leads to state."""
        return frozenset(t.source for t in self._edges.values() if t.target is state)

    def is_valid_path(self, path: Sequence[ContactState]) -> bool:
        """True when every consecutive pair of the (non-empty) path is an edge."""
        if not path:
            return False
        return all(pair in self._edges for pair in pairwise(path))

    def is_reversible(self, path: Sequence[ContactState]) -> bool:
        """Whether the reverse gripper motion undoes the path (section 2.2).

        Steps between stable states are reversible. A step into an unstable state is undone
        only if the stable state it falls into is not N: ``V/F -> V/E -> V/F`` is reversible,
        ``V/F -> V/E -> N`` is not.

        :raises ValueError: if the path is not a path of the graph or ends in an unstable state.
        """
        if not self.is_valid_path(path):
            raise ValueError(f"not a path of the graph: {format_path(path)}")
        if not path[-1].is_stable:
            raise ValueError(f"path ends in the unstable state {path[-1]}: {format_path(path)}")
        return not any(not a.is_stable and b is ContactState.N for a, b in pairwise(path))


def format_path(path: Sequence[ContactState]) -> str:
    """``N→E/E→E/F``, the notation of the paper's tables."""
    return "→".join(s.value for s in path)


def parse_path(text: str) -> tuple[ContactState, ...]:
    """Inverse of :func:`format_path`; also accepts ``->`` as the arrow.

    :raises ValueError: on an unknown state name.
    """
    parts = text.replace("->", "→").split("→")
    try:
        return tuple(ContactState(p.strip()) for p in parts)
    except ValueError:
        raise ValueError(f"not a path of contact states: {text!r}") from None


PAPER_GRAPH = TransitionGraph.from_paper()
