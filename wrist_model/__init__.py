"""Anatomical data shared by every component: hand presets, wrist frames and rigid-body
kinematics of the hand (pure numpy). The plant (Exudyn) and the controller's nominal model
both build on it, so neither depends on the other."""
from wrist_model.hand import DEFAULT_GRAVITY, HAND_PRESETS, STANDARD_GRAVITY, HandModel, hand_preset

__all__ = ["DEFAULT_GRAVITY", "HAND_PRESETS", "STANDARD_GRAVITY", "HandModel", "hand_preset"]
