"""The example cell files load: every section with its driver's model."""

from __future__ import annotations

from pathlib import Path

import pytest

from dlod.config import SECTIONS, load_section, read_toml, section_model

EXAMPLES = Path(__file__).parents[1] / "examples"


def test_the_cell_file_has_every_section_and_each_loads():
    cell = EXAMPLES / "cell.toml"
    assert set(read_toml(cell)) == set(SECTIONS)
    for section in SECTIONS:
        load_section(cell, section, section_model(section))


@pytest.mark.parametrize("section", list(SECTIONS))
def test_each_driver_example_is_the_cell_files_section(section):
    model = section_model(section)
    single = load_section(EXAMPLES / f"{section}.toml", section, model)
    assert single == load_section(EXAMPLES / "cell.toml", section, model)
