"""Fake devices behind a physical simulation; production code never imports this."""
