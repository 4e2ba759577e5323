"""State estimation from the vehicle's sensors (no ROS)."""
