"""ROS 2 node layer of semantic_nav (the only place here that may import rclpy/messages)."""
