"""pybullet stand-in for the planar quadruped / single-leg hopper."""
