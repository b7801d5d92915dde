"""DeviceBridge: the plant's FMU variables served by a device over UDP (hardware in the loop)."""
