"""Metrics, plots, reports and sweeps (no ROS)."""
