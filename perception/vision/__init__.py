"""The camera half of the paper: from images to persons in the robot frame (docs/vision.md)."""
