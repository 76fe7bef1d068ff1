"""Readers for the grasp datasets we support (Cornell, Jacquard) and the synthetic-scene generator."""
