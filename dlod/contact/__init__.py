"""The contact model as data: states, the transition graph, contact sets, signature tables
(Table 2 for vision, the F/T table derived from the plant)."""

from dlod.contact.contacts import (
    AllOf,
    AnyOf,
    Contact,
    ContactExpression,
    ContactPattern,
    NoContact,
    all_of,
    any_of,
    parse_contact_expression,
    state_of,
)
from dlod.contact.ft_table import FT_FEATURES, FT_TABLE
from dlod.contact.graph import (
    PAPER_GRAPH,
    Transition,
    TransitionGraph,
    TransitionKind,
    format_path,
    parse_path,
)
from dlod.contact.signatures import (
    TABLE_2,
    VISION_FEATURES,
    SignatureRow,
    SignatureTable,
    SignPattern,
)
from dlod.contact.states import (
    STABLE_STATES,
    ContactState,
    DloPrimitive,
    ObstaclePrimitive,
    Stability,
)

__all__ = [
    "FT_FEATURES",
    "FT_TABLE",
    "PAPER_GRAPH",
    "STABLE_STATES",
    "TABLE_2",
    "VISION_FEATURES",
    "AllOf",
    "AnyOf",
    "Contact",
    "ContactExpression",
    "ContactPattern",
    "ContactState",
    "DloPrimitive",
    "NoContact",
    "ObstaclePrimitive",
    "SignPattern",
    "SignatureRow",
    "SignatureTable",
    "Stability",
    "Transition",
    "TransitionGraph",
    "TransitionKind",
    "all_of",
    "any_of",
    "format_path",
    "parse_contact_expression",
    "parse_path",
    "state_of",
]
