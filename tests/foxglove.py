"""What Foxglove needs of a recording, checked with ``jsonschema`` (Draft 2020-12).

Foxglove reads an MCAP channel of schema encoding ``jsonschema`` and message encoding ``json``
as it is, and shows ``foxglove.*`` schemas in its own panels (Image, Log) when their fields are
Foxglove's. ``FOXGLOVE_FIELDS`` are those fields, with their JSON types, as Foxglove's published
schemas give them (foxglove/foxglove-sdk, ``schemas/jsonschema/CompressedImage.json`` and
``Log.json``; ``Log`` also requires all six).
"""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import cv2
import jsonschema  # type: ignore[import-untyped]
import numpy as np
from mcap.reader import make_reader

_TIME = {"sec": "integer", "nsec": "integer"}
FOXGLOVE_FIELDS: dict[str, dict[str, Any]] = {
    "foxglove.CompressedImage": {
        "timestamp": _TIME,
        "frame_id": "string",
        "data": "string",  # base64
        "format": "string",
    },
    "foxglove.Log": {
        "timestamp": _TIME,
        "level": None,  # oneOf consts 0-5
        "message": "string",
        "name": "string",
        "file": "string",
        "line": "integer",
    },
}
LOG_REQUIRED = {"timestamp", "level", "message", "name", "file", "line"}


def strict(rule: Any) -> Any:
    """The schema with ``additionalProperties: false`` on every object that lists its
    properties: a message must not carry fields its schema does not declare."""
    if isinstance(rule, list):
        return [strict(item) for item in rule]
    if not isinstance(rule, dict):
        return rule
    out = {key: strict(value) for key, value in rule.items()}
    if "properties" in out:
        out.setdefault("additionalProperties", False)
    return out


def validator(schema_json: bytes) -> jsonschema.Draft202012Validator:
    """A strict validator of a channel's schema; the schema itself checked first."""
    rule = json.loads(schema_json)
    jsonschema.Draft202012Validator.check_schema(rule)
    return jsonschema.Draft202012Validator(strict(rule))


def check_foxglove_schema(name: str, rule: dict[str, Any]) -> None:
    """A ``foxglove.*`` schema has Foxglove's fields, of Foxglove's types."""
    fields = FOXGLOVE_FIELDS[name]
    assert rule["title"] == name
    assert set(rule["properties"]) == set(fields)
    for field, kind in fields.items():
        found = rule["properties"][field]
        if isinstance(kind, dict):
            assert {k: v["type"] for k, v in found["properties"].items()} == kind
        elif kind is not None:
            assert found["type"] == kind
    if name == "foxglove.Log":
        assert [option["const"] for option in rule["properties"]["level"]["oneOf"]] == list(
            range(6)
        )
    if name == "foxglove.CompressedImage":
        assert rule["properties"]["data"]["contentEncoding"] == "base64"


def validate_recording(path: Path) -> dict[str, int]:
    """Every message of the file valid against its channel's schema, every ``foxglove.*``
    schema Foxglove's, every log line with Foxglove's required fields, every frame a JPEG
    OpenCV decodes; the message count per topic."""
    counts: dict[str, int] = {}
    validators: dict[int, jsonschema.Draft202012Validator] = {}
    with path.open("rb") as file:
        for schema, channel, message in make_reader(file).iter_messages():
            assert schema is not None
            assert (schema.encoding, channel.message_encoding) == ("jsonschema", "json")
            if channel.id not in validators:
                validators[channel.id] = validator(schema.data)
                if schema.name.startswith("foxglove."):
                    check_foxglove_schema(schema.name, json.loads(schema.data))
            data = json.loads(message.data)
            validators[channel.id].validate(data)
            if schema.name == "foxglove.Log":
                assert set(data) >= LOG_REQUIRED
            if schema.name == "foxglove.CompressedImage":
                assert data["format"] == "jpeg"
                raw = np.frombuffer(base64.b64decode(data["data"], validate=True), np.uint8)
                assert cv2.imdecode(raw, cv2.IMREAD_COLOR) is not None
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts
