"""MPC controller FMU (the [controller] issue): not built yet."""
