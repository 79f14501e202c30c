"""Thin ROS 2 nodes around modal_jump.core.

The nodes: ``stance_control_node``, ``mode_matching_node``, ``efficiency_node``,
``recorder_node``.  What they (and ``sim_bridge.bridge_node``) share, one concern a module:
``qos`` (profiles per stream), ``stamps`` (time stamps <-> ns), ``params`` (declared,
validated parameters), ``inputs`` (validated joint states, odometry), ``watchdog`` (stale
input), ``diagnostics`` (``/diagnostics``), ``startup`` (start gates, executors,
``run_node``), ``entry`` (the console scripts), ``drain`` (batched high-rate
subscriptions), ``wire`` (CDR of the 1 kHz messages); ``robot_setup`` (robot + controller
from the config files), ``recording`` (MCAP).
"""
