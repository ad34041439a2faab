"""fsgslam: ROS-free 2D laser SLAM after Skrzypczyński, *Spatial Uncertainty Management for SLAM*.

A typed facade over the native module ``fsgslam._native``; every algorithm runs in Rust.
"""

from ._native import ConfigError, FsgError, SensorModel, __version__

__all__ = ["ConfigError", "FsgError", "SensorModel", "__version__"]
