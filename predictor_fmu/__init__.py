"""Tremor predictor FMU (the [tremor] issue): not built yet."""
