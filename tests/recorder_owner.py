"""A control process for tests/test_record.py: records a counter at 100 Hz until stopped.

``python -m tests.recorder_owner OUT.mcap`` prints ``pid <recorder's child>``, then
``<count> <stamp_s>`` every tenth message. Ctrl-C (SIGINT) closes the recording and exits 130.
"""

from __future__ import annotations

import sys
import time

from dlod.record import schema
from dlod.record.messages import wrench_message
from dlod.record.writer import Recorder

PERIOD_S = 0.01


def main(path: str) -> int:
    try:
        with Recorder(path) as recorder:
            print(f"pid {recorder.pid}", flush=True)  # noqa: T201
            start, j = time.monotonic(), 0
            while True:
                now = time.monotonic()
                recorder.record(
                    schema.WRENCH, now, wrench_message([0.0] * 6, [0.0] * 6, sequence=j)
                )
                if j % 10 == 0:
                    print(f"{j} {now}", flush=True)  # noqa: T201
                j += 1
                time.sleep(max(0.0, start + j * PERIOD_S - time.monotonic()))
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
