"""``python -m fakes.scenarios list`` and ``python -m fakes.scenarios run NAME --out DIR``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fakes.scenarios.catalog import UNPRODUCIBLE, scenarios
from fakes.scenarios.scenario import Scenario, run


def main(argv: list[str] | None = None) -> int:
    """Run the command line; the exit status."""
    args = _parser().parse_args(argv)
    if args.command == "list":
        return _list()
    return _run(args.name, args.out, fast=args.fast, frames=args.frames)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m fakes.scenarios", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser(
        "list", help="one line per scenario: name, Table 2 row, material, obstacles"
    )
    runner = commands.add_parser("run", help="run one scenario and write its ground truth")
    runner.add_argument("name", help="a name from `list`")
    runner.add_argument("--out", type=Path, required=True, help="directory for the files")
    runner.add_argument("--fast", action="store_true", help="as fast as possible, not paced")
    runner.add_argument("--frames", action="store_true", help="also write camera frames")
    return parser


def _list() -> int:
    for scenario in scenarios().values():
        sys.stdout.write(_line(scenario) + "\n")
    for row in UNPRODUCIBLE:
        sys.stdout.write(f"# {row.row} not produced: {row.reason}\n")
    return 0


def _line(scenario: Scenario) -> str:
    return (
        f"{scenario.name:32s} {scenario.row:16s} {scenario.material.name:6s} "
        f"{scenario.obstacle_names}"
    )


def _run(name: str, out: Path, fast: bool, frames: bool) -> int:
    found = scenarios()
    if name not in found:
        sys.stderr.write(f"no scenario {name!r}; `python -m fakes.scenarios list` names them\n")
        return 2
    scenario = found[name]
    writer = None
    if frames:
        from fakes.camera import Renderer
        from fakes.scenarios.frames import FrameWriter, cell_camera

        writer = FrameWriter(out / "frames", Renderer(cell_camera()))
    try:
        result = run(scenario, realtime=not fast, observer=writer)
    finally:
        if writer is not None:
            writer.close()
    result.write(out)
    sequence = "->".join(result.settled_sequence())
    sys.stdout.write(f"{name}: {sequence} in {result.wrench[-1, 0]:.2f} s; wrote {out}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
