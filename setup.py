from glob import glob

from setuptools import find_packages, setup

package_name = 'circhyd_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.json')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='circhyd_ros maintainers',
    maintainer_email='maintainer@example.com',
    description='Simulation and control of a circular hydraulic actuator (ROS 2 Jazzy).',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            # the tools: one command with subcommands (circhyd_ros/cli/main.py)
            'circhyd = circhyd_ros.cli.main:main',
            # the nodes, for ros2 run
            'plant_sim = circhyd_ros.ros.plant_node:main',
            'angle_filter = circhyd_ros.ros.filter_node:main',
            'controller = circhyd_ros.ros.controller_node:main',
            'recorder = circhyd_ros.ros.recorder_node:main',
            'replay = circhyd_ros.ros.replay_node:main',
            'live_view = circhyd_ros.ros.live_view:main',
            # deprecated: the tools' former names, for one release (a notice on stderr)
            'run_experiment = circhyd_ros.cli.main:run_experiment_deprecated',
            'compare = circhyd_ros.cli.main:compare_deprecated',
            'report = circhyd_ros.cli.main:report_deprecated',
            'reevaluate = circhyd_ros.cli.main:reevaluate_deprecated',
        ],
    },
)
