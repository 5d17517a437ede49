"""ament_python package semantic_perception (colcon build or pip install -e)."""

from setuptools import find_packages, setup

PACKAGE = 'semantic_perception'
# Shared configuration lives in the repository's top-level config/ folder and is installed into
# this package's share directory, where semantic_perception.common.config.find_config looks.
CONFIG_FILES = ['../config/places.yaml', '../config/perception.yaml']

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={PACKAGE: ['data/*', 'network/*.proto']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', CONFIG_FILES),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='Semantic navigation maintainers',
    maintainer_email='maintainers@semantic-nav.example',
    description='Places CNN place categorization with one-vs-all classes and a Bayes filter',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'semantic-perception = semantic_perception.cli:main',
            'place_categorizer = semantic_perception.ros.place_categorizer:main',
            'place_filter = semantic_perception.ros.place_filter:main',
        ],
    },
)
