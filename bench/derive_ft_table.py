"""Derive the force/torque signature table from the simulated plant (not a test).

    python bench/derive_ft_table.py           # print the observations and the table
    python bench/derive_ft_table.py --write   # also rewrite FT_TABLE in dlod/contact/ft_table.py

Every scenario of ``fakes.scenarios`` (at its own speed) is run once (kept in ``$DLOD_CACHE/runs``,
about a minute for all the first time) and its wrench fed through the control loop's F/T path:
1 kHz samples into ``FeatureStream.push_wrench``, a tick every 10 ms, the detectors of
``dlod.skills.recognition.FT_DETECTION`` for the scenario's DLO on ``ft.M_abs`` (slope changes and
oscillations) and ``ft.F_abs`` (slope changes). Each run is fed noise-free (the paper's "ideal
sensor", 3.3) and with ``--seeds`` draws of the cell's F/T board noise (``cell_ft_noise``).

Events whose change falls in an acceleration or braking of the gripper are dropped (the
recognizer is blanked there too). An event belongs to a ground-truth transition when its change
lies between the transition's start and end, give or take ``--tolerance``. Per transition of the
graph (a Table 2 row) and per column, the signatures seen are generalised element by element: the
sign if it was always the same, ±1 if it was non-zero of both signs, a letter if anything else; a
column without any event is ``—``. A transition seen but never detected (blanked or too weak)
gets no row. Double contacts (the groove's trigger) are outside the graph and are left out.
"""

from __future__ import annotations

import argparse
import datetime
import re
import sys
import textwrap
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from dlod.contact import TABLE_2
from dlod.contact.ft_table import FT_FEATURES, FT_KINDS
from dlod.contact.signatures import SignatureTable
from dlod.skills.recognition import FT_DETECTION, ft_sensor
from fakes.scenarios.catalog import scenarios
from fakes.scenarios.ft_replay import (
    blanked,
    cell_ft_noise,
    ft_events,
    motion_ramps,
    truth_transitions,
)
from fakes.scenarios.recorded import recorded, source_revision

ROOT = Path(__file__).resolve().parents[1]
TABLE_FILE = ROOT / "dlod" / "contact" / "ft_table.py"
TOLERANCE_S = 0.15  # a line fit places a smooth change within about 0.1 s
LETTERS = {4: "abcd", 3: "swq"}


@dataclass
class Seen:
    """What the runs showed at one transition of the graph."""

    scenarios: set[str] = field(default_factory=set)
    runs: int = 0  # occurrences of the transition over all runs
    detected: int = 0  # occurrences with at least one event
    signatures: dict[str, list[tuple[int, ...]]] = field(default_factory=lambda: defaultdict(list))


def observe(seeds: int, tolerance_s: float) -> dict[str, Seen]:
    seen: dict[str, Seen] = defaultdict(Seen)
    noise = cell_ft_noise()
    for name, scenario in scenarios().items():
        detection = FT_DETECTION.get(scenario.material.name)
        if detection is None:
            print(f"# {name}: no F/T detection settings for {scenario.material.name}, skipped")
            continue
        sensor = ft_sensor(detection)
        run = recorded(scenario)
        ramps = motion_ramps(scenario)
        transitions = [t for t in truth_transitions(run) if t.in_graph]
        for seed in range(seeds + 1):
            events, _ = ft_events(run, detection.detectors(), noise if seed else None, seed)
            kept = [e for e in events if not blanked(e, ramps)]
            for transition in transitions:
                entry = seen[transition.label]
                entry.scenarios.add(name)
                entry.runs += 1
                near = [
                    e
                    for e in kept
                    if transition.start_s - tolerance_s <= e.change_t_s
                    and e.change_t_s <= transition.end_s + tolerance_s
                ]
                columns = [(c, e) for e in near for c in sensor.columns(e)]
                entry.detected += bool(columns)
                for column, event in columns:
                    entry.signatures[column].append(tuple(event.event.signature))
    return seen


def generalise(signatures: list[tuple[int, ...]]) -> str:
    """``(0,±1,c,1)`` from the signatures seen; ``—`` for none."""
    if not signatures:
        return "—"
    letters = LETTERS[len(signatures[0])]
    cells = []
    for j in range(len(signatures[0])):
        values = {s[j] for s in signatures}
        if len(values) == 1:
            cells.append(str(values.pop()))
        elif values == {-1, 1}:
            cells.append("±1")
        else:
            cells.append(letters[j])
    return "(" + ",".join(cells) + ")"


def table_text(seen: dict[str, Seen]) -> tuple[str, list[str]]:
    """The table's rows in Table 2's order, and the transitions left out with why."""
    order = [str(r) for r in TABLE_2.rows]
    lines, left_out = [], []
    for label in sorted(seen, key=lambda x: order.index(x) if x in order else len(order)):
        entry = seen[label]
        if not entry.detected:
            left_out.append(f"{label}: seen {entry.runs}x, never detected")
            continue
        cells = [generalise(entry.signatures.get(c, [])) for c in FT_FEATURES]
        line = " | ".join([f"{label:11s}", *(f"{c:12s}" for c in cells)])
        lines.append(f"{line} # {entry.detected}/{entry.runs} detected")
    left_out += [f"{x}: no scenario produced it at a usable time" for x in order if x not in seen]
    return "\n".join(lines), left_out


def report(seen: dict[str, Seen]) -> None:
    print(f"{'transition':13s} {'scenarios':34s} {'det/occ':>8s}  observed signatures per column")
    for label, entry in seen.items():
        names = ",".join(sorted(entry.scenarios))
        print(f"{label:13s} {names[:34]:34s} {entry.detected:>3d}/{entry.runs:<4d}")
        for column in FT_FEATURES:
            counts: dict[tuple[int, ...], int] = defaultdict(int)
            for signature in entry.signatures.get(column, []):
                counts[signature] += 1
            if counts:
                text = "  ".join(f"{s}x{n}" for s, n in sorted(counts.items()))
                print(f"{'':57s}{column:8s} {text}")


def write(seen: dict[str, Seen], text: str, left_out: list[str], seeds: int) -> None:
    SignatureTable.parse(FT_FEATURES, text, FT_KINDS).check_paths()
    source = TABLE_FILE.read_text()
    notes = "\n".join(f"#   {line}" for line in left_out)
    sources = "\n".join(
        textwrap.fill(
            f"{label}: {', '.join(sorted(entry.scenarios))}",
            width=96,
            initial_indent="#   ",
            subsequent_indent="#       ",
            break_on_hyphens=False,
        )
        for label, entry in seen.items()
        if entry.detected
    )
    block = (
        "# BEGIN DERIVED (bench/derive_ft_table.py --write)\n"
        f"# {datetime.date.today().isoformat()}, commit {source_revision(ROOT)}, "
        f"noise-free and {seeds} noise seeds\n"
        f"# Rows from (scenario runs):\n{sources}\n"
        f"# Left out:\n{notes}\n"
        'FT_TABLE = SignatureTable.parse(\n    FT_FEATURES,\n    kinds=FT_KINDS,\n    text="""\n'
        f"{text}\n"
        '""",\n)\n'
        "# END DERIVED"
    )
    pattern = re.compile(r"# BEGIN DERIVED.*?# END DERIVED", re.DOTALL)
    if not pattern.search(source):
        sys.exit(f"{TABLE_FILE}: no BEGIN/END DERIVED block")
    TABLE_FILE.write_text(pattern.sub(lambda _: block, source))
    print(f"wrote {TABLE_FILE.relative_to(ROOT)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=4, help="noisy runs per scenario")
    parser.add_argument("--tolerance", type=float, default=TOLERANCE_S, help="s around a change")
    parser.add_argument("--write", action="store_true", help="rewrite FT_TABLE in ft_table.py")
    args = parser.parse_args()
    seen = observe(args.seeds, args.tolerance)
    report(seen)
    text, left_out = table_text(seen)
    print("\nFT_TABLE (" + " | ".join(FT_FEATURES) + "):")
    print(text)
    print("\nleft out:\n  " + "\n  ".join(left_out))
    if args.write:
        write(seen, text, left_out, args.seeds)


if __name__ == "__main__":
    main()
