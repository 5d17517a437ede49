"""Place categorization for ROS 2: Places CNN, one-vs-all classes, Bayes filter.

This package also hosts what the other two packages share: the label set
(:mod:`semantic_perception.common.labels`), the place posterior record
(:mod:`semantic_perception.common.posterior`), typed configuration
(:mod:`semantic_perception.common.config`) and, in the node layer, the message conversions
(:mod:`semantic_perception.ros.conversions`). Importing the package does not import torch.
"""

__version__ = '0.1.0'
