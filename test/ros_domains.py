"""The ROS_DOMAIN_ID block of every test module that starts rclpy.

Each module takes its domain ids from its block here, so that two modules' graphs never meet
(a process of one module still winding down cannot reach the next module's nodes) and no test
meets the command-line tools run next to it (``modal-jump demo`` / ``bench`` / ``soak``, the
Makefile's default; checked by ``test_ros_domains.py``).  Fast DDS's default port mapping
(RTPS 2.2 §9.6.1.1: 7400 + 250 d + offsets < 65536) allows d <= 232.
"""
import zlib

BLOCKS = {
    'test_bridge_node': range(30, 70),
    # below the kernel's ephemeral ports (from 32768): Fast DDS's ports of d <= 100 end
    # under 32768, so a send socket's ephemeral port never reads as a DDS port
    'test_dds_profile': range(70, 72),
    'test_hostile_graph': range(90, 110),
    'test_installed': range(110, 120),
    'test_nodes_unit': range(120, 140),
    'test_flood': range(140, 144),
    'test_system_composed': range(160, 170),
    'test_system_processes': range(170, 180),
    'test_shutdown': range(180, 190),
    'test_recording': range(190, 200),
    'test_process_faults': range(206, 210),
    'test_published_values': range(210, 215),
    'test_runtime_params': range(215, 219),
    'test_raibert': range(222, 224),
    'test_namespaces': range(225, 227),
    'test_recorder_stall': range(227, 228),
    'test_flush_publishers': range(228, 229),
    'test_startup_errors': range(230, 231),
    'test_recorder_types': range(231, 232),
}


def block(module: str) -> range:
    """The domain ids of test module ``module`` (its ``__name__`` or file stem)."""
    return BLOCKS[module.rsplit('.', 1)[-1]]


def pick(module: str, key: str, ids: range | None = None) -> int:
    """One of ``ids`` (default: the module's block), chosen by ``key`` (a test id), stable
    across runs.
    """
    ids = block(module) if ids is None else ids
    return ids[zlib.crc32(key.encode()) % len(ids)]
