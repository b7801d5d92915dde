"""Forearm-wrist plant: settings and the Exudyn simulator (hand data: ``wrist_model``).

Exudyn is imported only when a simulator is built, so importing this package is cheap.
"""
from plant_exudyn.settings import PlantSettings
from plant_exudyn.simulator import WristPlantSimulator

__all__ = ["PlantSettings", "WristPlantSimulator"]
