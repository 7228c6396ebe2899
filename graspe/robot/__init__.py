"""graspe/robot."""
