"""The ROS 2 nodes of the stack: thin rclpy adapters over the ROS-free core.

One module per executable (``plant_simulator``, ``state_estimator``, ``friction_map_server``,
``state_predictor``, ``nmpc_controller``), each a small ``Node`` class and a ``main()``.
Shared glue: :mod:`.qos` (profiles), :mod:`.convert` (messages <-> core objects, once, at
the edge), :mod:`.params` (parameters declared from a table with descriptors and ranges),
:mod:`.diagnostics` (``/diagnostics``), :mod:`.matching` (inputs joined by stamp),
:mod:`.context` (what every node loads from ``config/``), :mod:`.runtime` (the ``main`` shape)
and :mod:`.topics` (names and types of the graph's topics).
"""
