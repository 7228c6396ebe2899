"""harness/worlds."""
