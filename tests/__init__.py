"""Tests; hardware-free, against the fakes."""
