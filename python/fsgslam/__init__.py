"""fsgslam: ROS-free 2D laser SLAM after Skrzypczyński, *Spatial Uncertainty Management for SLAM*.

A typed facade over the native module ``fsgslam._native``; every algorithm runs in Rust.

Units are SI throughout: metres, radians (degrees only where a field name says ``_deg``),
seconds. Poses are ``(x, y, phi)``.
"""

from ._native import (
    AltOdomConfig,
    ClusterConfig,
    ConfigError,
    EkfConfig,
    EkfStep,
    Estimate,
    ExtractorConfig,
    FitConfig,
    FsgError,
    FuzzyGrid,
    GridConfig,
    InputError,
    OdometryNoise,
    Pipeline,
    PipelineConfig,
    SensorConfig,
    SensorModel,
    SplitConfig,
    StepResult,
    Variant,
    WlsmConfig,
    __version__,
)

__all__ = [
    "AltOdomConfig",
    "ClusterConfig",
    "ConfigError",
    "EkfConfig",
    "EkfStep",
    "Estimate",
    "ExtractorConfig",
    "FitConfig",
    "FsgError",
    "FuzzyGrid",
    "GridConfig",
    "InputError",
    "OdometryNoise",
    "Pipeline",
    "PipelineConfig",
    "SensorConfig",
    "SensorModel",
    "SplitConfig",
    "StepResult",
    "Variant",
    "WlsmConfig",
    "__version__",
]
