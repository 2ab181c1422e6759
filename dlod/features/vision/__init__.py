"""Vision features of a DLO (section 4.2.1 of the paper): segmentation, base points, l a p g u.

::

    from dlod.features.vision import VisionConfig, extract, segment

    mask = segment(frame, reference)  # uint8, 255 = workpiece; reference=None: single frame
    features = extract(frame, reference, VisionConfig(gripper_region_px=(60, 180, 130, 240)))
    if features.valid:
        features.base_points, features.l, features.a, features.p, features.g, features.u

``segmentation`` (difference image, local binarisation), ``border`` (contour following, centre
line, base points), ``features`` (l, a, p, g, curvature; Table 2's u, p, g, n), ``pipeline``
(the pure functions and the pipeline that keeps and refreshes the reference), ``worker`` (the
pipeline in a child process fed by the camera), ``draw`` (base points and features on a frame).
"""

from dlod.features.vision.config import VisionConfig
from dlod.features.vision.draw import draw_features
from dlod.features.vision.features import VisionFeatures, VisionStatus, curvature
from dlod.features.vision.pipeline import VisionPipeline, analyse, extract, segment
from dlod.features.vision.worker import VisionSample, VisionWorker, VisionWorkerStats

__all__ = [
    "VisionConfig",
    "VisionFeatures",
    "VisionPipeline",
    "VisionSample",
    "VisionStatus",
    "VisionWorker",
    "VisionWorkerStats",
    "analyse",
    "curvature",
    "draw_features",
    "extract",
    "segment",
]
