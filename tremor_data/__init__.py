"""Tremor datasets: loader, synthetic subjects, preprocessing (the [data] issue): not built yet."""
