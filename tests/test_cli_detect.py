"""``dlod detect``: the example, parameters from file and flags, and garbage in."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dlod.cli import EXIT_INPUT_ERROR, main
from dlod.detect.config import load_detector_config
from dlod.detect.signal_file import load_signal

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "signals" / "hose_groove_moment.csv"
PARAMS = ROOT / "examples" / "detect" / "hose.toml"


def detect(
    capsys: pytest.CaptureFixture[str], *args: str | Path
) -> tuple[int, list[dict[str, Any]], str]:
    status = main(["detect", *map(str, args)])
    out, err = capsys.readouterr()
    return status, [json.loads(line) for line in out.splitlines()], err


def test_the_example_finds_the_papers_sequence(capsys):
    status, events, err = detect(capsys, EXAMPLE, "--column", "moment_nm", "--params", PARAMS)
    assert status == 0
    assert err == ""
    assert [(e["kind"], e["signature"]) for e in events] == [
        ("L", [0, 0, 1, 1]),  # N -> E/F: rising after constancy
        ("L", [0, 1, 1, 1]),  # E/F -> E/E: rising faster
        ("P", [-1, -1, 1]),  # slipping off: a drop and damped ringing
    ]
    assert [e["change_index"] for e in events] == pytest.approx([300, 600, 900], abs=3)


def test_the_console_script_runs_in_a_fresh_process(tmp_path):
    out = tmp_path / "run.png"
    result = subprocess.run(
        [sys.executable, "-m", "dlod", "detect", EXAMPLE, "--column", "1", "--preset", "hose",
         "--plot", out],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert len(result.stdout.splitlines()) == 2  # the oscillation detector is off
    assert "no oscillation parameters" in result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.stat().st_size > 20_000


def test_flags_override_the_file(capsys):
    # the file says dm_min = 2e-5; a dm_min above the first slope change hides it
    status, events, _ = detect(
        capsys, EXAMPLE, "--column", "moment_nm", "--params", PARAMS, "--dm-min", "5e-5"
    )
    assert status == 0
    assert [e["change_index"] for e in events if e["kind"] == "L"] == pytest.approx([600], abs=3)


def test_smoothing_keeps_the_transitions(capsys):
    status, events, _ = detect(
        capsys, EXAMPLE, "--column", "moment_nm", "--params", PARAMS, "--smoothing", "5"
    )
    assert status == 0
    assert [e["kind"] for e in events] == ["L", "L", "P"]


def test_npy_signals(tmp_path, capsys):
    signal = np.loadtxt(EXAMPLE, delimiter=",", skiprows=1)
    np.save(tmp_path / "one.npy", signal[:, 1])
    np.save(tmp_path / "two.npy", signal)
    status, one, _ = detect(capsys, tmp_path / "one.npy", "--params", PARAMS)
    assert status == 0
    status, two, _ = detect(capsys, tmp_path / "two.npy", "--column", "1", "--params", PARAMS)
    assert status == 0
    assert one == two
    assert len(one) == 3


def write(tmp_path: Path, name: str, content: str | bytes) -> Path:
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


BAD_SIGNALS = [
    ("nan.csv", "t,m\n0,1\n0.01,nan\n", ["m"], "nan.csv:3: column 'm' is nan"),
    ("inf.csv", "t,m\n0,1\n0.01,-inf\n", ["m"], "inf.csv:3: column 'm' is -inf"),
    ("empty.csv", "", [], "holds no samples"),
    ("header.csv", "t,m\n", ["m"], "has a header but no samples"),
    ("comments.csv", "# nothing\n\n", [], "holds no samples"),
    ("word.csv", "t,m\n0,1\n0.01,abc\n", ["m"], "word.csv:3: 'abc' in column 'm' is not a number"),
    ("short.csv", "t,m\n0,1\n0.01\n", ["m"], "short.csv:3: has 1 fields, no column 'm'"),
    ("cols.csv", "t,m\n0,1\n", [], "has 2 columns (t, m): choose one"),
    ("cols.csv", "t,m\n0,1\n", ["Mz"], "has no column 'Mz'; columns: t, m"),
    ("cols.csv", "t,m\n0,1\n", ["7"], "has no column '7'"),
    ("binary.csv", b"\x89PNG\r\n\x1a\n\x00\xff\xfe", [], "is not a UTF-8 text (CSV) file"),
    ("underscore.csv", "m\n1_000\n", [], "underscore.csv:2: '1_000' in column 'm' is not a number"),
    ("twice.csv", "m,m\n1,2\n", ["m"], "twice.csv:1: names the column 'm' twice"),
    ("missing.csv", None, [], "No such file or directory"),
]


@pytest.mark.parametrize(("name", "content", "column", "message"), BAD_SIGNALS)
def test_bad_signal_files_give_a_located_error(tmp_path, capsys, name, content, column, message):
    path = tmp_path / name if content is None else write(tmp_path, name, content)
    args = ["--column", *column] if column else []
    status, events, err = detect(capsys, path, *args, "--params", PARAMS)
    assert status == EXIT_INPUT_ERROR
    assert events == []
    assert err.startswith("dlod detect: error: ")
    assert message in err
    assert "Traceback" not in err


def test_a_first_row_with_a_number_is_data(tmp_path, capsys):
    # a timestamp column makes the first row look like text; its sample must not be lost
    rows = "".join(f"2026-12-14T10:00:{j:02d},{0.1 * j}\n" for j in range(60))
    path = write(tmp_path, "stamped.csv", rows)
    assert list(load_signal(path, "1")) == pytest.approx([0.1 * j for j in range(60)])


def test_a_byte_order_mark_is_not_part_of_the_first_name(tmp_path):
    path = write(tmp_path, "excel.csv", b"\xef\xbb\xbfmoment_nm\n0.1\n0.2\n")
    assert list(load_signal(path, "moment_nm")) == [0.1, 0.2]


def test_a_signal_shorter_than_the_warm_up_says_so(tmp_path, capsys):
    path = write(tmp_path, "short.csv", "m\n" + "0.1\n" * 100)
    status, events, err = detect(capsys, path, "--params", PARAMS)
    assert status == 0
    assert events == []
    assert "100 samples: the slope-change detector reports nothing before sample 191" in err


@pytest.mark.parametrize("target", ["missing-folder/run.png", "run.xyz"])
def test_a_plot_that_cannot_be_written(tmp_path, capsys, target):
    status, events, err = detect(
        capsys, EXAMPLE, "--column", "1", "--params", PARAMS, "--plot", tmp_path / target
    )
    assert status == EXIT_INPUT_ERROR
    assert len(events) == 3  # the results came out before the plot failed
    assert "cannot write" in err


@pytest.mark.parametrize(
    ("smoothing", "flags", "margin"), [(None, {}, 1), (5, {}, 3), (9, {"junction_margin": 2}, 2)]
)
def test_smoothing_sets_the_junction_margin_unless_given(smoothing, flags, margin):
    slope = load_detector_config(PARAMS, flags, smoothing=smoothing).slope
    assert slope is not None
    assert slope.junction_margin == margin


def test_absurd_samples_are_refused(tmp_path, capsys):
    path = write(tmp_path, "huge.csv", "m\n0.1\n1e300\n")
    status, events, err = detect(capsys, path, "--params", PARAMS)
    assert status == EXIT_INPUT_ERROR
    assert events == []
    assert "huge.csv:3: column 'm' is 1e300" in err


def test_bad_npy_files(tmp_path, capsys):
    np.save(tmp_path / "nan.npy", np.array([1.0, np.nan]))
    np.save(tmp_path / "text.npy", np.array(["a", "b"]))
    np.save(tmp_path / "cube.npy", np.zeros((2, 2, 2)))
    np.save(tmp_path / "empty.npy", np.zeros(0))
    write(tmp_path, "junk.npy", b"not numpy at all")
    expected = {
        "nan.npy": "sample 1 is nan",
        "text.npy": "not numbers",
        "cube.npy": "is a 3-D array",
        "empty.npy": "holds no samples",
        "junk.npy": "not a readable .npy array",
    }
    for name, message in expected.items():
        status, _, err = detect(capsys, tmp_path / name, "--params", PARAMS)
        assert status == EXIT_INPUT_ERROR, name
        assert message in err, (name, err)


BAD_PARAMS = [
    ("[slope\nk = 1\n", "not valid TOML", "line 1"),
    ("[slope]\npreset = 'hose'\nbogus = 1\n", "slope.bogus", "Unexpected keyword argument"),
    ("[slope]\npreset = 'rope'\n", "slope.preset", "unknown preset 'rope'"),
    ("[slope]\npreset = ['hose']\n", "slope.preset", "unknown preset ['hose']"),
    ("[slope]\npreset = 'hose'\nk = '80'\n", "slope.k", "valid integer"),
    ("[slope]\npreset = 'hose'\nk = 99999999999\n", "slope.k", "less than or equal to 10000"),
    ("[slope]\npreset = 'hose'\nk = 1\n", "slope.k", "greater than or equal to 3"),
    ("[slope]\nk = 80\n", "slope.eps_search", "required"),
    ("[oscillation]\nt_min = 5\na_min = 'x'\nn_min = 3\n", "oscillation.a_min", "valid number"),
    ("smoothing = 0\n", "smoothing", "from 1 to 10000"),
    ("gain = 2\n", "gain", "unknown key"),
    ("slope = 3\n", "slope", "must be a table"),
]


@pytest.mark.parametrize(("text", "key", "message"), BAD_PARAMS)
def test_bad_parameter_files_name_the_key(tmp_path, capsys, text, key, message):
    params = write(tmp_path, "params.toml", text)
    status, _, err = detect(capsys, EXAMPLE, "--column", "moment_nm", "--params", params)
    assert status == EXIT_INPUT_ERROR
    assert f"params.toml: {key}" in err or ("params.toml" in err and key in err)
    assert message in err


def test_bad_flag_values_name_the_parameter(capsys):
    status, _, err = detect(capsys, EXAMPLE, "--column", "1", "--preset", "hose", "--k", "1")
    assert status == EXIT_INPUT_ERROR
    assert "slope.k" in err


def test_no_parameters_at_all(capsys):
    status, _, err = detect(capsys, EXAMPLE, "--column", "1")
    assert status == EXIT_INPUT_ERROR
    assert "no detector configured" in err


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.text(alphabet="0123456789.,-+eEinfa#\n \t", max_size=300))
def test_any_text_is_read_or_refused_cleanly(tmp_path, capsys, text):
    path = write(tmp_path, "fuzz.csv", text)
    status = main(["detect", str(path), "--column", "0", "--preset", "hose"])
    out, err = capsys.readouterr()
    assert status in (0, EXIT_INPUT_ERROR)
    if status == EXIT_INPUT_ERROR:
        assert err.startswith("dlod detect: error: ")
        assert out == ""
