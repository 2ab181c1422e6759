"""The daemon's parts: the control socket's protocol from raw bytes, systemd's notify protocol
on a real datagram socket, the journal's priorities, real-time scheduling, the unit file."""

from __future__ import annotations

import io
import logging
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dlod.errors import ProtocolError
from dlod.service.journal import Journal, JournalOut, Priority
from dlod.service.notify import STATE_WAIT_S, Notifier
from dlod.service.protocol import (
    MAX_LINE_BYTES,
    Abort,
    Status,
    Submit,
    Wait,
    decode_reply,
    decode_request,
    encode,
)

ROOT = Path(__file__).resolve().parents[1]
UNIT = ROOT / "systemd" / "dlod.service"


@pytest.mark.parametrize(
    ("line", "decoded"),
    [
        (b'{"op":"submit","task":"/srv/t.json"}\n', Submit(op="submit", task="/srv/t.json")),
        (b'{"op": "status"}', Status(op="status")),
        (b'{"op":"abort"}\r\n', Abort(op="abort")),
        (b'{"op":"wait","run":3}\n', Wait(op="wait", run=3)),
    ],
)
def test_requests_decode_and_encode_back(line, decoded):
    assert decode_request(line) == decoded
    assert decode_request(encode(decoded)) == decoded


@pytest.mark.parametrize(
    ("line", "message"),
    [
        (b"status\n", "Invalid JSON"),
        (b'{"op":"reboot"}', "does not match any of the expected tags"),
        (b'{"task":"/t.json"}', "Unable to extract tag"),
        (b'{"op":"status","force":true}', "status.force: Extra inputs are not permitted"),
        (b'{"op":"wait","run":0}', "wait.run: Input should be greater than or equal to 1"),
        (b'{"op":"submit","task":""}', "submit.task: String should have at least 1 character"),
        (b'{"op":"submit"}', "submit.task: Field required"),
        (b"\xff\xfe", "Invalid JSON"),
        (b'{"op":"status"}' + b" " * MAX_LINE_BYTES, "a request of"),
    ],
)
def test_bad_requests_are_protocol_errors_that_say_what_is_wrong(line, message):
    with pytest.raises(ProtocolError, match="control socket") as raised:
        decode_request(line)
    assert message in str(raised.value)
    assert raised.value.data == line[:80]


@pytest.mark.parametrize("line", [b"nope\n", b"[1]\n", b'{"run":1}\n', b'{"ok":"yes"}\n'])
def test_bad_replies_are_protocol_errors(line):
    with pytest.raises(ProtocolError):
        decode_reply(line)
    assert decode_reply(b'{"ok":false,"error":"busy"}\n') == {"ok": False, "error": "busy"}


@pytest.fixture
def listener(tmp_path):
    path = tmp_path / "notify.sock"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
        sock.bind(str(path))
        sock.settimeout(2.0)
        yield path, sock


def test_the_notifier_sends_systemds_datagrams(listener):
    path, sock = listener
    notifier = Notifier({"NOTIFY_SOCKET": str(path)})  # closed below
    assert notifier.ready("idle; robot ok")
    assert sock.recv(4096) == b"READY=1\nSTATUS=idle; robot ok"
    assert notifier.status("run 1, step 2: lay onto E1")
    assert sock.recv(4096) == b"STATUS=run 1, step 2: lay onto E1"
    assert notifier.watchdog()
    assert sock.recv(4096) == b"WATCHDOG=1"
    assert notifier.stopping()
    assert sock.recv(4096) == b"STOPPING=1"
    notifier.close()
    assert not notifier.watchdog()


def test_a_full_queue_drops_status_at_once_and_ready_waits_for_room(listener):
    """systemd reads its socket all the time; one that does not is a queue of a few datagrams
    (``net.unix.max_dgram_qlen``) that fills."""
    path, sock = listener
    with Notifier({"NOTIFY_SOCKET": str(path)}) as notifier:
        sent = [notifier.status(f"tick {k}") for k in range(200)]
        assert 0 < sent.index(False) < 200  # the queue filled; the control loop never waited
        started = time.monotonic()
        assert not notifier.ready()  # READY waits STATE_WAIT_S for room, then gives up
        assert time.monotonic() - started >= 0.9 * STATE_WAIT_S
        sock.recv(4096)  # room for one
        assert notifier.ready()


def test_the_notifier_reaches_an_abstract_socket():
    name = f"dlod-test-{os.getpid()}"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
        sock.bind("\0" + name)
        sock.settimeout(2.0)
        with Notifier({"NOTIFY_SOCKET": "@" + name}) as notifier:
            assert notifier.ready()
        assert sock.recv(4096) == b"READY=1"


def test_without_systemd_the_notifier_does_nothing(tmp_path):
    assert not Notifier({}).ready()
    with Notifier({"NOTIFY_SOCKET": str(tmp_path / "nobody.sock")}) as gone:
        assert not gone.watchdog()  # nobody listens: no error either


@pytest.mark.parametrize(
    ("environ", "interval_s"),
    [
        ({"WATCHDOG_USEC": "2000000"}, 1.0),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}, 1.0),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"}, None),  # meant for another process
        ({"WATCHDOG_USEC": "0"}, None),
        ({"WATCHDOG_USEC": "2s"}, None),
        ({}, None),
    ],
)
def test_the_watchdog_interval_is_half_of_systemds(environ, interval_s):
    assert Notifier(environ).watchdog_interval_s == interval_s


def test_the_journal_prefixes_every_line_with_its_priority():
    stream = io.StringIO()
    journal = Journal(stream)
    journal.log(Priority.WARNING, "idle: max_force_n\nsecond line")
    out = JournalOut(journal, prefix="run 2: ")
    out.write("ok   1 establish_contact")
    out.write(" | 2.6 s\ntask succ")
    out.write("eeded\n")
    assert stream.getvalue().splitlines() == [
        "<4>idle: max_force_n",
        "<4>second line",
        "<6>run 2: ok   1 establish_contact | 2.6 s",
        "<6>run 2: task succeeded",
    ]
    assert out.lines == ["ok   1 establish_contact | 2.6 s", "task succeeded"]
    assert not out.isatty()


def test_the_journal_takes_the_drivers_log_records():
    stream = io.StringIO()
    journal = Journal(stream)
    root = logging.getLogger()
    before = list(root.handlers), root.level
    try:
        journal.take_logging()
        logging.getLogger("dlod.drivers.kuka_rsi").warning("robot: link lost")
        logging.getLogger("dlod.drivers.ft_sensor").error("ft: saturated")
        logging.getLogger("dlod").debug("not logged")
    finally:
        root.handlers[:] = before[0]
        root.setLevel(before[1])
    assert stream.getvalue().splitlines() == ["<4>robot: link lost", "<3>ft: saturated"]


def test_realtime_scheduling_is_taken_or_its_refusal_named():
    """In a child process: SCHED_FIFO must not leak into the test run. The thread started
    before (as the F/T driver's reader is) gets it too; one started after does not."""
    script = (
        "import os, threading; from dlod.service.realtime import enter_realtime\n"
        "go = threading.Event(); before = threading.Thread(target=go.wait); before.start()\n"
        "try:\n"
        "    refused = enter_realtime(10)\n"
        "    after = threading.Thread(target=go.wait); after.start()\n"
        "    ids = [0, before.native_id, after.native_id]\n"
        "    policies = [os.sched_getscheduler(i) & ~os.SCHED_RESET_ON_FORK for i in ids]\n"
        "finally:\n"
        "    go.set()\n"
        "print(policies == [os.SCHED_FIFO, os.SCHED_FIFO, os.SCHED_OTHER], refused)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=30, check=True
    )
    fifo, _, refused = done.stdout.partition(" ")
    if fifo == "True":
        assert "SCHED_FIFO" not in refused
    else:
        assert "SCHED_FIFO 10" in refused
        assert "LimitRTPRIO" in refused


def _verify(unit: Path) -> str:
    analyze = shutil.which("systemd-analyze")
    assert analyze is not None
    done = subprocess.run(
        [analyze, "verify", "--man=no", str(unit)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    return f"rc {done.returncode}: {done.stdout}{done.stderr}".strip()


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze")
def test_systemd_analyze_verify_finds_nothing_in_the_unit(tmp_path):
    """``verify`` exits 0 even on an unknown key: any output is a failure. ExecStart must
    name an executable, so the copy names this environment's ``dlod``."""
    dlod = Path(sys.executable).with_name("dlod")
    assert dlod.is_file(), "the dlod console script of this environment"
    text = UNIT.read_text().replace("/opt/dlod/bin/dlod", str(dlod))
    unit = tmp_path / "dlod.service"
    unit.write_text(text)
    assert _verify(unit) == "rc 0:"
    misspelt = tmp_path / "misspelt" / "dlod.service"
    misspelt.parent.mkdir()
    misspelt.write_text(text.replace("WatchdogSec=", "WatchDogSec="))
    assert "Unknown key 'WatchDogSec'" in _verify(misspelt)  # the check can fail


def test_the_unit_has_what_the_design_asks():
    lines = {line.strip() for line in UNIT.read_text().splitlines() if "=" in line}
    keys = {line.split("=", 1)[0]: line.split("=", 1)[1] for line in lines if line[0] != "#"}
    assert keys["Type"] == "notify"
    assert keys["ExecStart"].split()[1:4] == ["serve", "--config", "/etc/dlod/cell.toml"]
    assert "WatchdogSec" in keys
    assert int(keys["LimitRTPRIO"]) > 50  # above [service] rt_priority's default
    assert keys["LimitMEMLOCK"] == "infinity"
    assert "AF_CAN" in keys["RestrictAddressFamilies"].split()
    assert "DeviceAllow=char-video4linux rw" in lines
    assert keys.get("RestrictRealtime", "no") == "no"
    assert keys["KillMode"] == "mixed"  # SIGTERM to dlod, which closes its children itself
