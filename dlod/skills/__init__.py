"""Skills: sensori-motor primitives, state recognition, task model and runner."""

from dlod.skills.recognition import (
    FT_DETECTION,
    Evidence,
    FtDetection,
    Recognition,
    RecognitionConfig,
    RecognitionStatus,
    Recognizer,
    Sensor,
    ft_sensor,
    vision_sensor,
)

__all__ = [
    "FT_DETECTION",
    "Evidence",
    "FtDetection",
    "Recognition",
    "RecognitionConfig",
    "RecognitionStatus",
    "Recognizer",
    "Sensor",
    "ft_sensor",
    "vision_sensor",
]
