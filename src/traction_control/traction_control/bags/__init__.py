"""Bags: recording the stack, replaying recorded drives through it, reports from a bag.

Bags are rosbag2 (metadata version 9) with MCAP storage, written and read with rosbags;
mcap reads bags cut short. :mod:`.typestore` holds the message definitions a bag carries,
:mod:`.writer` writes bags in small flushed chunks, :mod:`.reader` reads complete or cut-off
bags, :mod:`.sequence` counts what arrived and what was missed, :mod:`.messages` decodes and
keys recorded messages, :mod:`.parts` names the parts of the graph whose inputs can be
replayed, :mod:`.replay` publishes a bag, :mod:`.rerun` re-runs a part of the graph on a bag's
inputs, :mod:`.compare` compares its outputs with the recorded ones, and :mod:`.report` computes
a run's metrics and plots from a bag alone. The recorder itself is the node
:mod:`traction_control.nodes.recorder`.
"""
