"""Forearm-wrist plant: hand presets (``hand``), settings and the Exudyn simulator.

Exudyn is imported only when a simulator is built, so importing this package is cheap.
"""
from plant_exudyn.hand import HAND_PRESETS, HandModel, hand_preset
from plant_exudyn.settings import PlantSettings
from plant_exudyn.simulator import WristPlantSimulator

__all__ = ["HAND_PRESETS", "HandModel", "hand_preset", "PlantSettings", "WristPlantSimulator"]
