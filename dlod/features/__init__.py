"""Feature extraction: 1-D vision features (mask, base points, l a p g u) and F/T features.

:class:`FeatureStream` is the one place the control loop reads features from, by name
(:mod:`dlod.features.names`), and where detectors are attached to them.
"""

from dlod.features.ft import FtFeatureConfig, FtFeatures, FtFeatureValues, FtSampleLike
from dlod.features.names import FEATURES, TABLE_2_FEATURES, FeatureSpec, feature_spec
from dlod.features.series import FeatureSample, FeatureSeries
from dlod.features.stream import (
    VISION_FIELDS,
    Detector,
    FeatureEvent,
    FeatureStream,
    FeatureStreamConfig,
    vision_values,
)

__all__ = [
    "FEATURES",
    "TABLE_2_FEATURES",
    "VISION_FIELDS",
    "Detector",
    "FeatureEvent",
    "FeatureSample",
    "FeatureSeries",
    "FeatureSpec",
    "FeatureStream",
    "FeatureStreamConfig",
    "FtFeatureConfig",
    "FtFeatureValues",
    "FtFeatures",
    "FtSampleLike",
    "feature_spec",
    "vision_values",
]
