"""graspe/planner."""
