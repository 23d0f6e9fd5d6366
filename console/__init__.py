"""Gesture teleoperation console: hand tracker -> filters -> IK -> smoothing -> arm link.

Layout:
  pipeline/   the pure control path (no threads, sockets or UI)
  robots/     per-robot settings and kinematic models
  inputs/     hand-frame sources (replayed recordings, scripted demo operator)
  links/      hardware links (the embedded simulated arm)
  runtime/    the fixed-rate control thread and its snapshot
  recording/  MCAP recording with ROS 2 message encoding
  bench/      benchmarks (`python -m console bench ...`)
"""

__version__ = "0.1.0"
