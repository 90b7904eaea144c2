"""graspcycle."""
