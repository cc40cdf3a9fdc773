"""
Bags in, numbers and pictures out; no ROS graph and no rclpy needed.

:mod:`.bag` reads a rosbag2 bag into numpy series, :mod:`.report` computes
the metrics table and CSV and implements ``tdectl analyze``, :mod:`.plots`
draws the figures, :mod:`.synth` writes a bag from an offline simulation.
The bag files themselves are written, read and scanned by
:mod:`tdectl_ros.bagio`.
Submodules are imported on use, so importing this package needs neither
rosbags nor matplotlib.
"""

__all__ = ['bag', 'plots', 'report', 'synth']
