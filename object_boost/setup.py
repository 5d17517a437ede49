"""ament_python package object_boost (colcon build or pip install -e)."""

from setuptools import find_packages, setup

PACKAGE = 'object_boost'
CONFIG_FILES: list[str] = []

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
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
        'console_scripts': [],
    },
)
