"""ROS 2 nodes of octnet_ros (thin shells over octnet_core)."""
