"""Grasp-rectangle service: oriented grasp rectangles and 7-D gripper poses from one RGB-D frame."""

__version__ = "0.1.0"
