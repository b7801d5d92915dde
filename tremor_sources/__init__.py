"""Tremor source, reference trajectory and user-intent FMUs (the [tremor] issue): not built yet."""
