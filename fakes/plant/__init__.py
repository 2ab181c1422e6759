"""MuJoCo plant: gripper, DLO and obstacles, with ground-truth contact states."""

from fakes.plant.materials import HOSE, MATERIALS, RULER, WIRE, Material
from fakes.plant.model import PlantConfig
from fakes.plant.motion import Move
from fakes.plant.obstacles import Obstacle, box, groove, pyramid, wedge
from fakes.plant.plant import Plant
from fakes.plant.truth import GroundTruth

__all__ = [
    "HOSE",
    "MATERIALS",
    "RULER",
    "WIRE",
    "GroundTruth",
    "Material",
    "Move",
    "Obstacle",
    "Plant",
    "PlantConfig",
    "box",
    "groove",
    "pyramid",
    "wedge",
]
