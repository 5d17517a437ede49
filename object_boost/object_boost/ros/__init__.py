"""ROS 2 node layer of object_boost (the only place here that may import rclpy/messages)."""
