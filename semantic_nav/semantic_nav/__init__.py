"""Semantic mapping on a pose graph and time-of-day semantic planning for ROS 2."""

__version__ = '0.1.0'
