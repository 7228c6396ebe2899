"""harness/sensor_models."""
