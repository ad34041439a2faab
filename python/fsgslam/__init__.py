"""fsgslam: ROS-free 2D laser SLAM after Skrzypczyński, *Spatial Uncertainty Management for SLAM*.

A typed facade over the native module ``fsgslam._native``; every algorithm runs in Rust.

Units are SI throughout: metres, radians (degrees only where a field name says ``_deg``),
seconds. Poses are ``(x, y, phi)``.
"""

from typing import TYPE_CHECKING, Any

from ._native import (
    AltOdomConfig,
    ClusterConfig,
    ConfigError,
    EkfConfig,
    EkfStep,
    Estimate,
    extract_segments,
    ExtractorConfig,
    FitConfig,
    Frame,
    FsgError,
    FuzzyGrid,
    GridConfig,
    HierarchyConfig,
    InputError,
    LocalizeResult,
    Localizer,
    LogReader,
    LoopMatcherConfig,
    Match,
    match_scans,
    OdometryNoise,
    OdomRecord,
    Pipeline,
    PipelineConfig,
    PoseGraphConfig,
    PreparedLog,
    prepare_log,
    read_log,
    infer_range_mode,
    range_mode_covering,
    RANGE_PROBE_SCANS,
    RangeModeInference,
    measure_range_noise,
    NOISE_PROBE_SCANS,
    read_scans,
    scan_rate_hz,
    read_tum,
    relations_error,
    ScanReader,
    ScanRecord,
    scenarios,
    SensorConfig,
    SensorModel,
    simulate,
    Simulation,
    SplitConfig,
    StepResult,
    Variant,
    WlsmConfig,
    write_mcap_scans,
    write_tum,
    DEFAULT_SYSTEM,
    SYSTEMS,
    __version__,
)
from .runs import Run, replay_log, run_scenario

if TYPE_CHECKING:
    from .batch import LogResult, replay_many

__all__ = [
    "LogResult",
    "replay_many",
    "Run",
    "PreparedLog",
    "prepare_log",
    "DEFAULT_SYSTEM",
    "SYSTEMS",
    "replay_log",
    "run_scenario",
    "scan_rate_hz",
    "AltOdomConfig",
    "ClusterConfig",
    "ConfigError",
    "EkfConfig",
    "EkfStep",
    "Estimate",
    "extract_segments",
    "ExtractorConfig",
    "FitConfig",
    "Frame",
    "FsgError",
    "FuzzyGrid",
    "GridConfig",
    "HierarchyConfig",
    "InputError",
    "LocalizeResult",
    "Localizer",
    "LogReader",
    "LoopMatcherConfig",
    "Match",
    "match_scans",
    "OdometryNoise",
    "OdomRecord",
    "Pipeline",
    "PipelineConfig",
    "PoseGraphConfig",
    "read_log",
    "infer_range_mode",
    "range_mode_covering",
    "RANGE_PROBE_SCANS",
    "RangeModeInference",
    "measure_range_noise",
    "NOISE_PROBE_SCANS",
    "read_scans",
    "read_tum",
    "relations_error",
    "ScanReader",
    "ScanRecord",
    "scenarios",
    "SensorConfig",
    "SensorModel",
    "simulate",
    "Simulation",
    "SplitConfig",
    "StepResult",
    "Variant",
    "WlsmConfig",
    "write_mcap_scans",
    "write_tum",
    "__version__",
]


if not TYPE_CHECKING:
    # Hidden from type checkers, which would otherwise take any misspelt name for this.

    def __getattr__(name: str) -> Any:
        # The batch module is loaded on first use: `python -m fsgslam.batch` must find it not
        # yet imported by the package, else runpy warns that it runs a second copy.
        if name in ("LogResult", "replay_many"):
            from . import batch

            return getattr(batch, name)
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
