"""ROS 2 node layer of semantic_perception: message conversions and thin node adapters.

Only modules in ``ros/`` subpackages may import rclpy or message packages (checked by
``test/test_import_rule.py``).
"""
