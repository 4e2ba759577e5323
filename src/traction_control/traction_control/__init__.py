"""Preview-based NMPC traction control for connected electric vehicles.

Implements Tavolo et al., "Nonlinear Model Predictive Control for Preview-Based
Traction Control" (University of Surrey).  Equation numbers in docstrings and
comments are the paper's.  The core (model, control, estimation, friction, sim,
analysis) imports no ROS; ``traction_control.nodes`` wraps it as rclpy nodes.
"""

__version__ = "0.1.0"
