"""Thin ROS 2 nodes around modal_jump.core."""
