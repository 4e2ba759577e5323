"""Scenarios, driver, sensors and the in-process closed loop (no ROS)."""
