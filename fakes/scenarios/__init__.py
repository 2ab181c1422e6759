"""Scenarios: one per transition of the contact graph, and the groove task."""
