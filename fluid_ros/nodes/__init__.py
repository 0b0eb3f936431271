"""rclpy nodes: thin adapters between ROS 2 topics/parameters and the core objects."""
