"""harness/robots."""
