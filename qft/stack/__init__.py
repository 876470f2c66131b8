"""Flight stacks as they run: discrete filters, the firmware attitude loop, ArduPilot and PX4 models."""
