"""Console-script entry points of the nodes (``ros2 run modal_jump <exe>``).

A node module imports rclpy (the bridge also pybullet) before its ``main`` installs the
shutdown handlers of :func:`modal_jump.nodes.startup.run_node`.  A Ctrl-C in that time would
end the process with a ``KeyboardInterrupt`` traceback out of some import.  Here the module is
imported under a SIGINT handler that exits with status 0 and no output, as a Ctrl-C of the
running node does; :func:`~modal_jump.nodes.startup.init_process` then replaces the handler.
This module imports nothing of ROS.
"""

from __future__ import annotations

import importlib
import signal


def _interrupted(signum, frame) -> None:
    raise SystemExit(0)


def run_module_main(module: str) -> None:
    """Import ``module`` with SIGINT exiting quietly, then call its ``main()``."""
    signal.signal(signal.SIGINT, _interrupted)
    main = importlib.import_module(module).main
    main()


def stance_control_node() -> None:
    run_module_main('modal_jump.nodes.stance_control_node')


def mode_matching_node() -> None:
    run_module_main('modal_jump.nodes.mode_matching_node')


def efficiency_node() -> None:
    run_module_main('modal_jump.nodes.efficiency_node')


def recorder_node() -> None:
    run_module_main('modal_jump.nodes.recorder_node')


def sim_bridge_node() -> None:
    run_module_main('sim_bridge.bridge_node')
