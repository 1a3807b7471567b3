"""Perception: from detections to the inputs the machine consumes (installed as ``ioi_fsm.perception``).

This package holds the path from what a robot's perception produces (tracked
people, faces, sound directions) to the per-person inputs s, f, h. The core
(:mod:`ioi_fsm`) never imports it.
"""

__all__: list[str] = []
