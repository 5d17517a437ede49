"""ament_python package semantic_nav (colcon build or pip install -e)."""

from setuptools import find_packages, setup

PACKAGE = 'semantic_nav'
CONFIG_FILES = ['../config/costs.yaml', '../config/demo_world.yaml',
                '../config/mapping.yaml', '../config/replay.yaml', '../config/rooms.yaml']

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', CONFIG_FILES),
        (f'share/{PACKAGE}/launch', ['launch/semantic_nav.launch.py']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='Semantic navigation maintainers',
    maintainer_email='maintainers@semantic-nav.example',
    description='Semantic grid maps on a GTSAM pose graph and a scheduled semantic planner',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'semantic-nav = semantic_nav.cli:main',
            'semantic_planner = semantic_nav.ros.planner_node:main',
            'semantic_mapper = semantic_nav.ros.semantic_mapper:main',
            'semantic_nav_stack = semantic_nav.ros.stack:main',
            'semantic_nav_bag_play = semantic_nav.ros.bag_player:main',
        ],
    },
)
