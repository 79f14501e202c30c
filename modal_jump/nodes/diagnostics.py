"""``/diagnostics``: one ``DiagnosticStatus`` per node, published on a timer.

Time base: every node stamps its ``DiagnosticArray`` with the wall clock (ROS system time),
with or without ``use_sim_time``.  The diagnostics describe the processes (rates,
rejections, watchdogs that measure wall time) and are published on a wall timer, also while
simulated time stands still; a sim-time stamp would then stand still too, and the nodes of
one system (the stance node on sim time, the others not) would report on two time bases.
The bridge gives the simulated time as the value ``sim_time``.
"""
from __future__ import annotations

from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from modal_jump.nodes.qos import DIAGNOSTICS_QOS

__all__ = ['DiagnosticsPublisher']


class DiagnosticsPublisher:
    """Publish one ``DiagnosticStatus`` on ``/diagnostics`` every ``period`` seconds.

    ``status_fn() -> (level, message, values)`` supplies the content; ``level`` is one of
    ``DiagnosticStatus.OK/WARN/ERROR``, ``values`` a mapping of key -> number/str (floats
    written with 6 significant digits, strings as they are).  The status is named after the
    node (``robot1/stance_control_node`` in namespace ``/robot1``).  :meth:`publish` may also
    be called directly (e.g. on a fatal error).

    Parameters
    ----------
    node : rclpy.node.Node
    status_fn : callable
        ``() -> (level, message, values)``.
    period : float
        [s] of wall (steady) time.
    hardware_id : str
    """

    OK = DiagnosticStatus.OK
    WARN = DiagnosticStatus.WARN
    ERROR = DiagnosticStatus.ERROR

    def __init__(self, node, status_fn: Callable[[], tuple], period: float = 1.0,
                 hardware_id: str = 'modal_jump'):
        from rclpy.clock import Clock, ClockType
        self._node = node
        self._wall = Clock(clock_type=ClockType.SYSTEM_TIME)   # the stamps (module notes)
        self._fn = status_fn
        # the node's fully qualified name without the leading '/': unique when several
        # namespaced systems share the absolute /diagnostics (the node name alone in the
        # default namespace)
        self._name = node.get_fully_qualified_name().lstrip('/')
        self._hw = hardware_id
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        # Wall (steady) timer: diagnostics keep coming while simulated time stands still (a
        # stalled bridge, a lockstep loop waiting).
        self.timer = node.create_timer(period, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    @staticmethod
    def _fmt(v) -> str:
        if isinstance(v, float):
            return f'{v:.6g}'
        return str(v)

    def publish(self) -> None:
        """Publish the current status now."""
        level, message, values = self._fn()
        st = DiagnosticStatus(level=level, name=self._name, message=message,
                              hardware_id=self._hw)
        st.values = [KeyValue(key=str(k), value=self._fmt(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self._wall.now().to_msg()
        arr.status = [st]
        self.pub.publish(arr)
