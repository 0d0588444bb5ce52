"""Shared ROS-free pieces: typed configuration, compiled kernels, drive records, bag I/O."""
