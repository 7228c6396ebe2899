"""graspe."""
