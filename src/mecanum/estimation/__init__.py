"""Pose estimation: encoder odometry and its rectification from absolute fixes."""
