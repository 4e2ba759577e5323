"""The node graph run as separate processes: start, isolate, wait, run, stop.

:mod:`.topology` names the graph; :mod:`.processes` starts and always stops the node
processes; :mod:`.monitor` is the orchestrator's own rclpy node; :mod:`.session` is one run;
:mod:`.demo` runs the step-mu experiment through the graph and writes results and the report.
"""
