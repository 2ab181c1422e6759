"""The control socket's protocol: one JSON object per line, each way. Pure: bytes in, values out.

Requests, by ``op``; every reply has ``ok``, and ``error`` when it is false:

- ``{"op": "submit", "task": "/abs/task.json"}``: check the task and run it next; the reply has
  the run's number ``run``, or ``errors`` (``FILE:LINE:COLUMN: message`` lines) when the task
  is invalid, or ``error`` when the daemon is busy;
- ``{"op": "status"}``: ``status``, the daemon's state (:class:`~dlod.service.daemon.Daemon`);
- ``{"op": "abort"}``: stop the running task with a ramp; ``run`` is the run aborted, or null;
- ``{"op": "wait", "run": 3}``: the reply comes when run 3 has ended: its ``result``.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from dlod.errors import ProtocolError

DEVICE = "control socket"
MAX_LINE_BYTES = 64 * 1024
"""A longer line is refused (a task is sent by path, never inline)."""


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Submit(_Request):
    """Run the task file at ``task`` (an absolute path the daemon can read)."""

    op: Literal["submit"]
    task: str = Field(min_length=1)


class Status(_Request):
    """The daemon's state."""

    op: Literal["status"]


class Abort(_Request):
    """Stop the running task with a ramp."""

    op: Literal["abort"]


class Wait(_Request):
    """Reply when run ``run`` has ended."""

    op: Literal["wait"]
    run: int = Field(ge=1)


Request = Annotated[Submit | Status | Abort | Wait, Field(discriminator="op")]
_REQUEST: TypeAdapter[Submit | Status | Abort | Wait] = TypeAdapter(Request)


def decode_request(line: bytes) -> Submit | Status | Abort | Wait:
    """One request line.

    :raises ~dlod.errors.ProtocolError: not JSON, not a request, or too long.
    """
    if len(line) > MAX_LINE_BYTES:
        message = f"a request of {len(line)} bytes (at most {MAX_LINE_BYTES})"
        raise ProtocolError(DEVICE, message, line)
    try:
        return _REQUEST.validate_json(line)
    except ValidationError as error:
        first = error.errors()[0]
        where = ".".join(str(part) for part in first["loc"]) or "request"
        raise ProtocolError(DEVICE, f"{where}: {first['msg']}", line) from error


def encode(message: BaseModel | dict[str, Any]) -> bytes:
    """A request or reply as its line."""
    data = message.model_dump() if isinstance(message, BaseModel) else message
    return json.dumps(data, separators=(",", ":")).encode() + b"\n"


def decode_reply(line: bytes) -> dict[str, Any]:
    """One reply line.

    :raises ~dlod.errors.ProtocolError: not a JSON object with ``ok``.
    """
    try:
        reply = json.loads(line)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ProtocolError(DEVICE, f"a reply that is not JSON: {error}", line) from error
    if not isinstance(reply, dict) or not isinstance(reply.get("ok"), bool):
        raise ProtocolError(DEVICE, "a reply without ok", line)
    return reply


def refusal(error: str, **fields: Any) -> dict[str, Any]:  # noqa: ANN401 - JSON values
    """A reply saying no."""
    return {"ok": False, "error": error, **fields}
