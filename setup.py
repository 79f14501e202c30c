"""ament_python package modal_jump (also installable with plain pip into a venv)."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'modal_jump'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['modal_jump', 'modal_jump.*', 'sim_bridge', 'sim_bridge.*']),
    # Data files (config/*.yaml, *.json, the Fast DDS profile *.xml, the URDFs) live in
    # share/modal_jump only, where modal_jump.core.package_data finds them (its KINDS mirror
    # these entries).
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.json')
         + glob('config/*.xml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/urdf', glob('modal_jump/urdf/*.urdf')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='modal_jump developers',
    maintainer_email='modal-jump@example.org',
    description='Modal matching jumping control for series-elastic legged robots',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'modal-jump = modal_jump.cli:main',
            'mode_matching_node = modal_jump.nodes.entry:mode_matching_node',
            'stance_control_node = modal_jump.nodes.entry:stance_control_node',
            'efficiency_node = modal_jump.nodes.entry:efficiency_node',
            'recorder_node = modal_jump.nodes.entry:recorder_node',
            'sim_bridge_node = modal_jump.nodes.entry:sim_bridge_node',
        ],
    },
)
