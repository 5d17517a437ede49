"""ament_python package object_boost (colcon build or pip install -e)."""

from setuptools import find_packages, setup

PACKAGE = 'object_boost'
CONFIG_FILES = ['../config/object_boost.yaml']

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={PACKAGE: ['data/*', 'data/*/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', CONFIG_FILES),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='Semantic navigation maintainers',
    maintainer_email='maintainers@semantic-nav.example',
    description='Object classifications boosted by NYU Depth V2 place priors',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'object-boost = object_boost.cli:main',
            'object_booster = object_boost.ros.object_booster:main',
        ],
    },
)
