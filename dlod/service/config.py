"""The ``[service]`` section of the cell file: where ``dlod serve`` listens and records."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from dlod.service.realtime import DEFAULT_RT_PRIORITY


class ServiceConfig(BaseModel):
    """How the daemon runs (every key optional; ``dlod serve``'s flags override them)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    socket: Path = Path("/run/dlod/control.sock")
    """The control socket (``dlod ctl``); systemd's ``RuntimeDirectory=dlod`` makes its folder."""
    record_dir: Path | None = Path("/var/lib/dlod/recordings")
    """Every run is recorded here as ``run-NNNN-TASK.mcap``; None: nothing is recorded."""
    realtime: bool = False
    """SCHED_FIFO for the control process's threads and mlockall, where the unit allows them
    (``LimitRTPRIO``, ``LimitMEMLOCK``); refused, the daemon logs it and runs on."""
    rt_priority: int = Field(DEFAULT_RT_PRIORITY, ge=1, le=99)
    """Their SCHED_FIFO priority."""
    status_interval_s: float = Field(1.0, gt=0.0, le=60.0)
    """How often ``STATUS=`` is updated for ``systemctl status``."""
