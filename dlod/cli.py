"""The ``dlod`` command line."""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from dlod import __version__
from dlod.errors import DlodError

EXIT_INPUT_ERROR = 2  # bad input or configuration, or a device that fails: one line, no traceback

_SLOPE_FLAGS = {
    "k": int,
    "eps_search": int,
    "sigma_max": float,
    "maxdev_max": float,
    "dm_ratio_min": float,
    "dm_min": float,
    "jump_min": float,
    "junction_margin": int,
}
_OSCILLATION_FLAGS = {"t_min": int, "a_min": float, "n_min": int, "t_max": int}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dlod`` console script; returns the exit status."""
    words = list(sys.argv[1:] if argv is None else argv)
    parser = _parser(with_probes=words[:1] == ["probe"])
    args = parser.parse_args(words)
    try:
        return int(args.handler(args))
    except DlodError as error:
        sys.stderr.write(f"dlod {args.command}: error: {error}\n")
        return EXIT_INPUT_ERROR


def _parser(*, with_probes: bool) -> argparse.ArgumentParser:
    """The parser; ``with_probes`` imports the drivers (OpenCV, python-can) for ``dlod probe``."""
    parser = argparse.ArgumentParser(
        prog="dlod", description="Robot manipulation of deformable linear objects."
    )
    parser.add_argument("--version", action="version", version=f"dlod {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_detect(commands)
    _add_check(commands)
    _add_schema(commands)
    _add_replay(commands)
    _add_run(commands)
    _add_demo(commands)
    _add_serve(commands)
    _add_ctl(commands)
    _add_probe(commands, with_probes)
    return parser


_PROBES = (
    ("robot", "dlod.drivers.kuka_rsi.probe"),
    ("ft", "dlod.drivers.ft_sensor.probe"),
    ("camera", "dlod.drivers.camera.probe"),
)
"""``dlod probe DEVICE``: each module has ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``."""


def _add_probe(
    commands: argparse._SubParsersAction[argparse.ArgumentParser], with_probes: bool
) -> None:
    probe = commands.add_parser(
        "probe",
        help="bring-up: watch one device's link live (rates, latency, errors)",
        description="Open one device as the cell would, watch it and print its statistics.",
    )
    if not with_probes:  # another command: the drivers need not be imported
        return
    devices = probe.add_subparsers(dest="device", required=True, metavar="DEVICE")
    for name, module_name in _PROBES:
        module = importlib.import_module(module_name)
        parser = devices.add_parser(name, help=module.HELP, description=module.__doc__)
        module.add_arguments(parser)
        parser.set_defaults(handler=module.run)


def _add_detect(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    detect = commands.add_parser(
        "detect",
        help="run the transition detectors over a recorded feature signal",
        description=(
            "Run the slope-change (L) and oscillation (P) detectors over one signal and print "
            "one JSON line per event. Parameters: --preset, then --params FILE.toml, then flags."
        ),
    )
    detect.add_argument("signal", type=Path, help="a .csv file (one column chosen) or a .npy array")
    detect.add_argument("--column", help="CSV column name or 0-based index")
    _add_detector_options(detect)
    detect.add_argument("--plot", type=Path, metavar="OUT.png", help="draw the run (extra 'plot')")
    detect.set_defaults(handler=_detect)


def _add_detector_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", type=Path, metavar="FILE.toml", help="detector parameters")
    parser.add_argument(
        "--preset", choices=["hose", "ruler"], help="the paper's Figure 12 slope-change set"
    )
    parser.add_argument("--smoothing", type=int, metavar="N", help="moving-average length")
    slope = parser.add_argument_group("slope-change detector (L)")
    for name, kind in _SLOPE_FLAGS.items():
        slope.add_argument(f"--{name.replace('_', '-')}", type=kind, dest=name)
    oscillation = parser.add_argument_group("oscillation detector (P)")
    for name, kind in _OSCILLATION_FLAGS.items():
        oscillation.add_argument(f"--{name.replace('_', '-')}", type=kind, dest=name)


def _add_replay(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    replay = commands.add_parser(
        "replay",
        help="re-run the detectors over a recording and compare with what ran online",
        description=(
            "Read one feature of a recording (MCAP), run the detectors over it as the control "
            "loop did (restarting where it restarted) and print one JSON line per event: the "
            "replayed ones, the ones recorded online, then a comparison. Parameters: those the "
            "recording holds, unless --preset, --params FILE.toml or flags are given."
        ),
    )
    replay.add_argument("recording", type=Path, help="an MCAP file written by dlod")
    replay.add_argument(
        "--feature", default="ft.M_abs", help="the feature to replay (default: ft.M_abs, |M|)"
    )
    _add_detector_options(replay)
    replay.add_argument(
        "--plot", type=Path, metavar="OUT.png", help="draw signal, Δm_ratio and events"
    )
    replay.set_defaults(handler=_replay)


def _detect(args: argparse.Namespace) -> int:
    from dlod.detect.config import load_detector_config
    from dlod.detect.offline import run_detectors
    from dlod.detect.signal_file import load_signal

    config = load_detector_config(
        args.params,
        slope_overrides=_given(args, _SLOPE_FLAGS),
        oscillation_overrides=_given(args, _OSCILLATION_FLAGS),
        preset=args.preset,
        smoothing=args.smoothing,
    )
    if config.slope is None and config.oscillation is None:
        raise DlodError("no detector configured: give --preset, --params FILE.toml or the flags")
    samples = load_signal(args.signal, args.column)
    for name, params in (("slope-change", config.slope), ("oscillation", config.oscillation)):
        if params is None:
            _note(f"no {name} parameters, that detector is off")
    if config.slope is not None and len(samples) <= config.slope.warm_up:
        _note(
            f"{len(samples)} samples: the slope-change detector reports nothing before sample "
            f"{config.slope.warm_up} (2k + 2 eps_search + 1)"
        )
    run = run_detectors(samples, config.slope, config.oscillation, config.smoothing)
    for event in run.events:
        sys.stdout.write(json.dumps(event.to_dict()) + "\n")
    if args.plot is not None:
        from dlod.detect.plot import plot_run

        plot_run(run, args.plot, title=str(args.signal))
    return 0


def _add_run(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    run = commands.add_parser(
        "run",
        help="run a task file on the cell (--config CELL.toml) or the simulated cell (--sim)",
        description=(
            "Check the task, open the cell, run its steps on the 100 Hz control loop and record "
            "everything. Exit 0 if the task succeeded, 1 if a step, a limit or a device failed "
            "(the robot stopped with a ramp), 2 if the task or cell file is invalid (nothing "
            "moved), 130 if interrupted (Ctrl-C, SIGTERM: the robot stopped with a ramp)."
        ),
    )
    run.add_argument("task", type=Path, metavar="TASK.json")
    where = run.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true", help="the simulated cell, in process")
    where.add_argument(
        "--config", type=Path, metavar="CELL.toml", help="the cell's drivers and limits"
    )
    run.add_argument(
        "--simulation", metavar="NAME", help="with --sim: the simulated cell (a scenario name)"
    )
    run.add_argument("--record", type=Path, metavar="RUN.mcap", help="record the run (MCAP)")
    run.add_argument(
        "--realtime",
        action="store_true",
        help="SCHED_FIFO and mlockall once the drivers are open, as dlod serve's [service] "
        "realtime (needs LimitRTPRIO/LimitMEMLOCK or root; refused, a warning)",
    )
    run.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    import asyncio

    from dlod.skills.session import RunOptions, run

    options = RunOptions(
        task=args.task,
        config=args.config,
        sim=args.sim,
        simulation=args.simulation,
        record=args.record,
        realtime=args.realtime,
    )
    return _run_reporting(lambda: asyncio.run(run(options)), "run")


def _run_reporting(call: Callable[[], int], command: str) -> int:
    """Run ``call``: located task errors as FILE:LINE:COLUMN lines (exit 2), a device that fails
    as one line (exit 1)."""
    from dlod.errors import DeviceError, TaskFileError

    try:
        return call()
    except TaskFileError as error:
        for line, column, message in error.errors:
            sys.stderr.write(f"{error.path}:{line}:{column}: error: {message}\n")
        sys.stderr.write(f"dlod {command}: the task was not run: nothing moved\n")
        return EXIT_INPUT_ERROR
    except DeviceError as error:
        sys.stderr.write(f"dlod {command}: error: {error}\n")
        return 1


def _add_serve(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    serve = commands.add_parser(
        "serve",
        help="the daemon: the cell's drivers open, tasks submitted with dlod ctl",
        description=(
            "Open the cell's drivers, listen on the control socket and run each task submitted "
            "with dlod ctl on the 100 Hz control loop, recording every run; idle, the loop holds "
            "the robot still and checks the limits and links. systemd's notify protocol: "
            "READY=1, WATCHDOG=1, STATUS=, STOPPING=1. SIGTERM stops the running task with a "
            "ramp and exits 0; exit 1 if a device cannot be opened, 2 for a bad cell file."
        ),
    )
    serve.add_argument("--config", type=Path, required=True, metavar="CELL.toml")
    serve.add_argument("--socket", type=Path, help="overrides [service] socket")
    records = serve.add_mutually_exclusive_group()
    records.add_argument("--record-dir", type=Path, help="overrides [service] record_dir")
    records.add_argument("--no-record", action="store_true", help="record nothing")
    serve.set_defaults(handler=_serve)


def _serve(args: argparse.Namespace) -> int:
    import asyncio

    from dlod.config import load_section, read_toml
    from dlod.service.config import ServiceConfig
    from dlod.service.daemon import Daemon
    from dlod.service.journal import Journal

    has_section = "service" in read_toml(args.config)
    service = load_section(args.config, "service", ServiceConfig) if has_section else None
    service = service or ServiceConfig()
    changes: dict[str, object] = {}
    if args.socket is not None:
        changes["socket"] = args.socket
    if args.record_dir is not None or args.no_record:
        changes["record_dir"] = None if args.no_record else args.record_dir
    service = service.model_copy(update=changes)
    journal = Journal()
    journal.take_logging()
    daemon = Daemon(args.config, service, journal=journal)
    return _run_reporting(lambda: asyncio.run(daemon.serve()), "serve")


def _add_ctl(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from dlod.service.config import ServiceConfig

    ctl = commands.add_parser(
        "ctl",
        help="talk to dlod serve: submit a task, its status, abort",
        description=(
            "Exit codes: submit --wait and wait end with the run's (0 succeeded, 1 failed, "
            "130 aborted); 2 for a task the daemon found invalid (nothing moved); 1 when the "
            "daemon cannot be reached or refuses (busy, stopping)."
        ),
    )
    default = ServiceConfig().socket
    ctl.add_argument("--socket", type=Path, default=default, help=f"default {default}")
    actions = ctl.add_subparsers(dest="action", required=True, metavar="ACTION")
    submit = actions.add_parser("submit", help="check a task file and run it next")
    submit.add_argument("task", type=Path, metavar="TASK.json")
    submit.add_argument("--wait", action="store_true", help="follow the run to its end")
    wait = actions.add_parser("wait", help="wait for a run to end; print its report")
    wait.add_argument("run", type=int)
    status = actions.add_parser("status", help="idle or running, the step, the links")
    status.add_argument("--json", action="store_true")
    actions.add_parser("abort", help="stop the running task with a ramp")
    ctl.set_defaults(handler=_ctl)


def _ctl(args: argparse.Namespace) -> int:
    from dlod.service.ctl import main as ctl_main

    return ctl_main(args.socket, args.action, args)


DEMO_TASK = Path("examples/tasks/hose_into_groove.json")


def _add_demo(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    demo = commands.add_parser(
        "demo",
        help="the paper's groove task on the simulated cell: a recording and a plot",
        description=(
            "Run the paper's task of inserting a hose into a U-groove by contact-state "
            "transitions (examples/tasks/hose_into_groove.json: N -> E/E1 -> E/E1 & (E/E2 | "
            "E/E3) -> E/F1 -> E/F1 & E/F2) on the simulated cell with a tilting tool, in "
            "simulated time; write the recording (MCAP) and a plot of |M|, the events and the "
            "states into --out."
        ),
    )
    demo.add_argument("--task", type=Path, default=DEMO_TASK, help=f"default {DEMO_TASK}")
    demo.add_argument("--out", type=Path, default=Path("dlod-demo"), help="default dlod-demo/")
    demo.set_defaults(handler=_demo)


def _demo(args: argparse.Namespace) -> int:
    import asyncio

    from dlod.errors import ConfigError, OutputError
    from dlod.skills.session import RunOptions, run

    if not args.task.is_file():
        raise ConfigError(
            args.task, "no such task file: run dlod demo in the repository, or give --task"
        )
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(args.out, str(error)) from error
    recording, plot = args.out / "demo.mcap", args.out / "demo.png"
    options = RunOptions(task=args.task, sim=True, record=recording)
    code = _run_reporting(lambda: asyncio.run(run(options)), "demo")
    if recording.is_file():
        from dlod.record.plot import plot_task_run

        plot_task_run(recording, plot, title=f"dlod demo: {args.task.name}")
        sys.stdout.write(f"plot: {plot}\n")
    return code


def _add_check(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    check = commands.add_parser(
        "check",
        help="validate a task file and check it against the graph and the cell; moves nothing",
        description=(
            "Validate a task file (JSON) and check it statically: every step's transition in "
            "the contact-state graph, the named primitives, the speeds and travels against the "
            "task's and the cell's limits. Problems go to stderr as FILE:LINE:COLUMN: lines; "
            "exit 0 if the task may run (warnings allowed), 2 if not."
        ),
    )
    check.add_argument("task", type=Path, metavar="TASK.json")
    check.add_argument(
        "--config",
        type=Path,
        metavar="CELL.toml",
        help="the cell file whose limits apply (default: the task's cell.config, if any)",
    )
    check.set_defaults(handler=_check)


def _check(args: argparse.Namespace) -> int:
    from dlod.errors import TaskFileError
    from dlod.skills.check import check_file, describe

    try:
        report = check_file(args.task, args.config)
    except TaskFileError as error:
        for line, column, message in error.errors:
            sys.stderr.write(f"{error.path}:{line}:{column}: error: {message}\n")
        _summary(len(error.errors), 0)
        return EXIT_INPUT_ERROR
    for line, column, finding in report.located():
        sys.stderr.write(f"{args.task}:{line}:{column}: {finding}\n")
    errors, warnings = len(report.errors), len(report.warnings)
    if errors:
        _summary(errors, warnings)
        return EXIT_INPUT_ERROR
    task = report.task.model
    limits = report.cell.source if report.cell is not None else "no cell file (--config)"
    extra = f", {warnings} warning{'s' * (warnings != 1)}" if warnings else ""
    steps = len(task.steps)
    sys.stdout.write(
        f"{args.task}: ok{extra}: cell {task.cell.name!r}, {steps} step{'s' * (steps != 1)}, "
        f"limits of {limits}\n"
    )
    for row in describe(task):
        sys.stdout.write(row + "\n")
    return 0


def _summary(errors: int, warnings: int) -> None:
    text = f"{errors} error{'s' * (errors != 1)}"
    if warnings:
        text += f", {warnings} warning{'s' * (warnings != 1)}"
    sys.stderr.write(f"dlod check: {text}: the task must not run\n")


def _add_schema(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    schema = commands.add_parser(
        "schema",
        help="print the JSON Schema of task files",
        description="Print the JSON Schema (draft 2020-12) of task files, for editors and tools.",
    )
    schema.add_argument("--output", type=Path, metavar="FILE", help="write it here instead")
    schema.set_defaults(handler=_schema)


def _schema(args: argparse.Namespace) -> int:
    from dlod.errors import OutputError
    from dlod.skills.task import TaskFile

    text = json.dumps(TaskFile.model_json_schema(), indent=2, ensure_ascii=False) + "\n"
    if args.output is None:
        sys.stdout.write(text)
        return 0
    try:
        args.output.write_text(text, encoding="utf-8")
    except OSError as error:
        raise OutputError(args.output, error.strerror or str(error)) from None
    return 0


def _replay(args: argparse.Namespace) -> int:
    from dlod.detect.config import load_detector_config
    from dlod.record.replay import replay

    slope, oscillation = _given(args, _SLOPE_FLAGS), _given(args, _OSCILLATION_FLAGS)
    config = None
    if args.params or args.preset or args.smoothing or slope or oscillation:
        config = load_detector_config(
            args.params,
            slope_overrides=slope,
            oscillation_overrides=oscillation,
            preset=args.preset,
            smoothing=args.smoothing,
        )
    result = replay(args.recording, args.feature, config)
    if not result.complete:
        _note("the recording has no summary (cut short): read up to its last chunk", "replay")
    if not result.has_detect_channel:
        _note(f"no /detect/{args.feature}: restarts only after invalid samples", "replay")
    if result.config.slope is None:
        _note("no slope-change parameters, that detector is off", "replay")
    if result.config.oscillation is None:
        _note("no oscillation parameters, that detector is off", "replay")
    lines = [e.to_dict() for e in result.events] + result.online_dicts() + [result.comparison()]
    for line in lines:
        sys.stdout.write(json.dumps(line) + "\n")
    if args.plot is not None:
        from dlod.detect.plot import plot_run

        plot_run(
            result.run,
            args.plot,
            title=f"{args.recording.name}: {args.feature}",
            online=result.online_samples(),
        )
    return 0


def _note(text: str, command: str = "detect") -> None:
    sys.stderr.write(f"dlod {command}: note: {text}\n")


def _given(args: argparse.Namespace, flags: dict[str, type]) -> dict[str, Any]:
    return {name: getattr(args, name) for name in flags if getattr(args, name) is not None}


if __name__ == "__main__":
    sys.exit(main())
