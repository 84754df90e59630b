"""ROS 2 layer of estimation_nodes: thin rclpy nodes over the sysid library."""
