"""graspe/fusion."""
