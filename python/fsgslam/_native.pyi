"""Type stubs of the native module ``fsgslam._native`` (checked with ``mypy.stubtest``)."""

from collections.abc import Iterator, Sequence
from os import PathLike
from typing import Any, Literal, Optional, Union, final, overload

import numpy as np
import numpy.typing as npt

__all__ = [
    "FsgError",
    "ConfigError",
    "InputError",
    "Variant",
    "SensorConfig",
    "OdometryNoise",
    "GridConfig",
    "ClusterConfig",
    "SplitConfig",
    "FitConfig",
    "ExtractorConfig",
    "WlsmConfig",
    "AltOdomConfig",
    "EkfConfig",
    "PoseGraphConfig",
    "LoopMatcherConfig",
    "HierarchyConfig",
    "PipelineConfig",
    "SensorModel",
    "FuzzyGrid",
    "Estimate",
    "EkfStep",
    "StepResult",
    "Pipeline",
    "LocalizeResult",
    "Localizer",
    "Match",
    "extract_segments",
    "match_scans",
    "ScanRecord",
    "OdomRecord",
    "LogReader",
    "read_log",
    "ScanReader",
    "read_scans",
    "PreparedLog",
    "prepare_log",
    "range_mode_covering",
    "scan_rate_hz",
    "RangeModeInference",
    "infer_range_mode",
    "RANGE_PROBE_SCANS",
    "measure_range_noise",
    "NOISE_PROBE_SCANS",
    "relations_error",
    "write_tum",
    "read_tum",
    "write_mcap_scans",
    "Frame",
    "Simulation",
    "scenarios",
    "simulate",
    "SYSTEMS",
    "DEFAULT_SYSTEM",
    "__version__",
]

__version__: str
SYSTEMS: tuple[str, ...]
"""The names of the systems, the default first: ('hierarchical', 'paper', 'baseline')."""
DEFAULT_SYSTEM: str
"""The default system: 'hierarchical'."""

_F64 = npt.NDArray[np.float64]
_Ranges = Union[npt.NDArray[np.float64], npt.NDArray[np.float32]]
_Pose = Union[Sequence[float], npt.NDArray[np.float64]]
_Path = Union[str, PathLike[str]]
_Scans = Union[npt.NDArray[np.float64], npt.NDArray[np.float32], npt.NDArray[np.uint16]]

class FsgError(Exception):
    """Base class of fsgslam errors."""

class ConfigError(FsgError):
    """A parameter out of its domain."""

class InputError(FsgError):
    """Input data refused: a scan, a time stamp, a pose, a log or relations file."""

@final
class Variant:
    """The LMS 200 variant: field of view (deg) and angular resolution (deg)."""

    field_of_view: int
    """Field of view: 100 or 180 (deg)."""
    resolution: float
    """Angular resolution: 1, 0.5 or 0.25 (deg)."""
    def __new__(cls, *, field_of_view: int = ..., resolution: float = ...) -> Variant: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class SensorConfig:
    """Sensor model parameters (paper §II; `fsg_core::sensor::SensorConfig`)."""

    range_mode: str
    """Range mode: '8m', '16m', '32m' (mm units) or '80m' (cm units)."""
    variant: Variant
    """Field of view and resolution."""
    bias: str
    """Range bias correction of eq. (1): 'paper' or 'none'."""
    sigma_phi_deg: float
    """Bearing standard deviation σ_φ (deg)."""
    min_range_m: float
    """Shortest valid range (m)."""
    sigma_r_scale: float
    """Scale of the range standard deviation of eq. (3) (dimensionless)."""
    def __new__(cls, *, range_mode: str = ..., variant: Variant = ..., bias: str = ..., sigma_phi_deg: float = ..., min_range_m: float = ..., sigma_r_scale: float = ...) -> SensorConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class OdometryNoise:
    """Wheel-odometry noise (`fsg_core::odometry::wheel::OdometryNoise`)."""

    k_r: float
    """Right-wheel travel variance per metre travelled (m²/m)."""
    k_l: float
    """Left-wheel travel variance per metre travelled (m²/m)."""
    wheelbase_m: float
    """Nominal wheelbase (m)."""
    def __new__(cls, *, k_r: float = ..., k_l: float = ..., wheelbase_m: float = ...) -> OdometryNoise: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class GridConfig:
    """Fuzzy support grid (`fsg_core::frontend::grid::GridConfig`, paper §III)."""

    cell_size_m: float
    """Cell size (m)."""
    half_extent_m: float
    """Half the side of the square window around the sensor (m)."""
    lambda_: float
    """Dombi union parameter λ (dimensionless)."""
    k_occupied: float
    """Height k_O of one reading's occupancy, per update (dimensionless, in (0, 1))."""
    k_empty: float
    """Height k_E of one reading's emptiness, per update (dimensionless, in (0, 1))."""
    sigma_band: float
    """Band b of the range uncertainty (in σ_r; dimensionless)."""
    phi_i_max_deg: float
    """Largest incidence angle φ_i (deg)."""
    beam_width_factor: float
    """Beam footprint width as a multiple of the scan's angular step (dimensionless)."""
    no_return_range_m: float
    """Range up to which a no-return beam marks cells empty (m)."""
    decay: float
    """Decay factor of the stored evidence per update (dimensionless, in (0, 1])."""
    def __new__(cls, *, cell_size_m: float = ..., half_extent_m: float = ..., lambda_: float = ..., k_occupied: float = ..., k_empty: float = ..., sigma_band: float = ..., phi_i_max_deg: float = ..., beam_width_factor: float = ..., no_return_range_m: float = ..., decay: float = ...) -> GridConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...
    def scaled_to_rate(self, rate_hz: float) -> GridConfig: ...

@final
class ClusterConfig:
    """Clustering of the supported points (`fsg_core::frontend::cluster::ClusterConfig`)."""

    phi_i_max_deg: float
    """Largest incidence angle of a valid reading φ_i,max (deg)."""
    sigma_band: float
    """Width of the range band (in σ_r; dimensionless)."""
    min_points: int
    """Smallest group kept (points)."""
    max_skipped: int
    """Most removed beams between two retained neighbours that the band bridges (beams)."""
    def __new__(cls, *, phi_i_max_deg: float = ..., sigma_band: float = ..., min_points: int = ..., max_skipped: int = ...) -> ClusterConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class SplitConfig:
    """Splitting of clusters into lines (`fsg_core::frontend::iepf::SplitConfig`)."""

    method: str
    """'iepf' (the paper's) or 'split-and-merge' (the baseline's)."""
    k_sigma: float
    """Split threshold in normal standard deviations of the farthest point (dimensionless)."""
    min_distance_m: float
    """Floor of the split threshold d_min (m)."""
    merge_probability: float
    """Probability of the χ² merge gate, 2 dof (dimensionless)."""
    min_points: int
    """Smallest segment kept (points)."""
    min_length_m: float
    """Shortest segment kept (m)."""
    def __new__(cls, *, method: str = ..., k_sigma: float = ..., min_distance_m: float = ..., merge_probability: float = ..., min_points: int = ..., min_length_m: float = ...) -> SplitConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class FitConfig:
    """Weighted line fit (`fsg_core::frontend::linefit::FitConfig`)."""

    max_iterations: int
    """Most reweighting iterations (count)."""
    tolerance_rad: float
    """Convergence tolerance on the change of the normal angle α (rad)."""
    def __new__(cls, *, max_iterations: int = ..., tolerance_rad: float = ...) -> FitConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class ExtractorConfig:
    """Segment extraction (`fsg_core::frontend::ExtractorConfig`)."""

    use_support: bool
    """Keep only points supported by the grid (paper mode)."""
    support_threshold: float
    """Support threshold τ on μ_S (dimensionless, in [0, 1])."""
    cluster: ClusterConfig
    """Clustering."""
    split: SplitConfig
    """Splitting."""
    fit: FitConfig
    """Line fit."""
    def __new__(cls, *, use_support: bool = ..., support_threshold: float = ..., cluster: ClusterConfig = ..., split: SplitConfig = ..., fit: FitConfig = ...) -> ExtractorConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...
    @staticmethod
    def baseline() -> ExtractorConfig: ...

@final
class WlsmConfig:
    """WLSM scan matching (`fsg_core::matching::wlsm::WlsmConfig`, paper §IV)."""

    model: str
    """Correspondence weights: 'point-to-line' or 'uniform'."""
    max_iterations: int
    """Most Gauss–Newton iterations (count)."""
    tolerance_translation_m: float
    """Convergence threshold on the translation step (m)."""
    tolerance_rotation_rad: float
    """Convergence threshold on the rotation step (rad)."""
    tolerance_mahalanobis: float
    """Convergence threshold on the Mahalanobis length of the step (standard deviations)."""
    freeze_after: int
    """Iterations at the final gate after which the pairs are frozen (count)."""
    gate_initial_m: float
    """Initial correspondence gate (m)."""
    gate_final_m: float
    """Final correspondence gate (m)."""
    gate_shrink: float
    """Factor by which the gate shrinks per iteration, in (0, 1] (dimensionless)."""
    coarse_stride: int
    """Use every n-th current point while the gate shrinks (count)."""
    chi2_gate_probability: float
    """Probability of the χ² gate on a pair's normalised residual; 0 disables it (dimensionless)."""
    gap_absolute_m: float
    """Absolute part of the largest gap joined into a reference polyline (m)."""
    gap_relative: float
    """Range-proportional part of the gap, in point spacings r·δθ (dimensionless)."""
    tangent_window_m: float
    """Arc length over which the surface tangent is fitted; 0 uses the segment (m)."""
    min_points: int
    """Smallest number of valid points in either scan (count)."""
    min_pairs: int
    """Smallest number of accepted pairs (count)."""
    covariance_inflation: float
    """Factor applied to the match covariance (dimensionless)."""
    degeneracy_ratio: float
    """Ratio λ_min/λ_max below which a direction is unobservable (dimensionless)."""
    degenerate_sigma_m: float
    """Smallest standard deviation along an unobservable direction (m)."""
    def __new__(cls, *, model: str = ..., max_iterations: int = ..., tolerance_translation_m: float = ..., tolerance_rotation_rad: float = ..., tolerance_mahalanobis: float = ..., freeze_after: int = ..., gate_initial_m: float = ..., gate_final_m: float = ..., gate_shrink: float = ..., coarse_stride: int = ..., chi2_gate_probability: float = ..., gap_absolute_m: float = ..., gap_relative: float = ..., tangent_window_m: float = ..., min_points: int = ..., min_pairs: int = ..., covariance_inflation: float = ..., degeneracy_ratio: float = ..., degenerate_sigma_m: float = ...) -> WlsmConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class AltOdomConfig:
    """Alternative odometry (`fsg_core::odometry::altodom::AltOdomConfig`)."""

    """Fuse WLSM with wheel odometry when both exist."""
    fuse_degenerate: bool
    """Fuse a degenerate match with the wheel increment instead of replacing it (lidar-only: with the constant-increment guess after a good match)."""
    min_overlap: float
    """Smallest ratio of pairs to valid current points of a usable match (dimensionless)."""
    max_mean_chi2: float
    """Largest mean χ² per degree of freedom of a usable match (dimensionless)."""
    """Probability of the WLSM–wheel consistency gate; 0 disables it (dimensionless)."""
    deskew_max_speed_m_s: float
    """Largest speed trusted for the motion correction (m/s)."""
    deskew_max_rate_rad_s: float
    """Largest turn rate trusted for the motion correction (rad/s)."""
    lidar_only_guess: str
    """Initial guess without wheel odometry: 'constant-increment', 'constant-velocity' or 'identity'."""
    prior_sigma_m: float
    """Standard deviation of the lidar-only prior per translation component (m)."""
    prior_sigma_rad: float
    """Standard deviation of the lidar-only prior on the rotation (rad)."""
    bridge_accel_m_s2: float
    """RMS acceleration of the feature-scan bridge (m/s²)."""
    bridge_accel_rad_s2: float
    """RMS angular acceleration of the bridge (rad/s²)."""
    max_jump_m: float
    """Largest distance of a match's increment from the guessed one (m)."""
    cross_check_probability: float
    """Probability of the re-keying cross-check; 0 disables it (dimensionless)."""
    keyframe_translation_m: float
    """Distance from the keyframe beyond which a new keyframe is taken (m; 0: every scan)."""
    keyframe_rotation_rad: float
    """Rotation from the keyframe beyond which a new keyframe is taken (rad)."""
    keyframe_min_overlap: float
    """Smallest pair ratio for keeping the keyframe (dimensionless)."""
    local_map: bool
    """Match against a local map of two keyframes."""
    lidar_only_recovery: bool
    """Without wheels, recover untrusted matches with a correlative search."""
    recovery_search_m: float
    """Half-width of the recovery's translation window (m)."""
    recovery_search_rad: float
    """Half-width of the recovery's rotation window (rad)."""
    def __new__(cls, *, fuse_degenerate: bool = ..., min_overlap: float = ..., max_mean_chi2: float = ..., deskew_max_speed_m_s: float = ..., deskew_max_rate_rad_s: float = ..., lidar_only_guess: str = ..., prior_sigma_m: float = ..., prior_sigma_rad: float = ..., bridge_accel_m_s2: float = ..., bridge_accel_rad_s2: float = ..., max_jump_m: float = ..., cross_check_probability: float = ..., keyframe_translation_m: float = ..., keyframe_rotation_rad: float = ..., keyframe_min_overlap: float = ..., local_map: bool = ..., lidar_only_recovery: bool = ..., recovery_search_m: float = ..., recovery_search_rad: float = ...) -> AltOdomConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class EkfConfig:
    """EKF-SLAM (`fsg_core::ekf::EkfConfig`, paper §V)."""

    capacity: int
    """Most map features (count)."""
    max_observations: int
    """Most observed segments per update (count)."""
    ic_probability: float
    """Probability of the individual-compatibility χ²₂ gate (dimensionless)."""
    jc_probability: float
    """Probability of the joint-compatibility gate (dimensionless)."""
    overlap_tolerance_m: float
    """Tolerance of the extent overlap test (m)."""
    max_relative_angle_rad: float
    """Largest relative orientation of a compatible pair (rad)."""
    max_candidates: int
    """IC candidates kept per observation (count)."""
    jcbb_node_budget: int
    """JCBB node budget per update (count)."""
    validation: str | tuple[str, int, int]
    """New features: 'off' or ('tentative', confirm_after, max_age) (EKF steps)."""
    augment_ambiguous: bool
    """Whether an ambiguous observation (IC-compatible, left unpaired) becomes a new feature."""
    fault_sigma_m: float
    """Translation σ of the prediction-fault hypothesis (m; 0 with fault_sigma_rad = off)."""
    fault_sigma_rad: float
    """Heading σ of the prediction-fault hypothesis (rad)."""
    fault_min_gain: int
    """Extra pairings the fault hypothesis needs to be accepted (count)."""
    prune_missed_after: int
    """Misses in view after which a never re-observed feature is removed (EKF steps; 0 = off)."""
    visibility_range_m: float
    """Range within which a feature counts as in view for pruning (m)."""
    def __new__(cls, *, capacity: int = ..., max_observations: int = ..., ic_probability: float = ..., jc_probability: float = ..., overlap_tolerance_m: float = ..., max_relative_angle_rad: float = ..., max_candidates: int = ..., jcbb_node_budget: int = ..., validation: str | tuple[str, int, int] = ..., augment_ambiguous: bool = ..., fault_sigma_m: float = ..., fault_sigma_rad: float = ..., fault_min_gain: int = ..., prune_missed_after: int = ..., visibility_range_m: float = ...) -> EkfConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class PoseGraphConfig:
    """The global level's pose graph (`fsg_core::global::graph::PoseGraphConfig`): SE(2) nodes at the local-map bases, Gauss–Newton/Levenberg–Marquardt with a Cauchy kernel on loop edges."""

    max_nodes: int
    """Capacity in nodes, node 0 the gauge (count, 1..=2048); the dense normal matrix takes 9.4 MB at 512 nodes."""
    max_edges: int
    """Capacity in edges (count, ≥ 1)."""
    max_iterations: int
    """Gauss–Newton / Levenberg–Marquardt iterations per optimisation (count, ≥ 1)."""
    robust_kernel: float
    """Width c of the Cauchy kernel on an edge's Mahalanobis distance (standard deviations, dimensionless; 0 = plain least squares)."""
    robust_sequential: bool
    """Whether the robust kernel also applies to the sequential edges."""
    tolerance: float
    """Convergence threshold on the step (m, rad) and the relative cost change (dimensionless)."""
    def __new__(cls, *, max_nodes: int = ..., max_edges: int = ..., max_iterations: int = ..., robust_kernel: float = ..., robust_sequential: bool = ..., tolerance: float = ...) -> PoseGraphConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class LoopMatcherConfig:
    """Loop-closure matching between local maps (`fsg_core::matching::correlative::LoopMatcherConfig`): correlative branch-and-bound search over a likelihood field, point-to-line refinement."""

    resolution_m: float
    """Fine cell size of the likelihood field and of the translation search (m)."""
    sigma_m: float
    """Width σ of the Gaussian likelihood field (m)."""
    search_xy_m: float
    """Half-width of the translation window around the guess, per axis (m)."""
    search_phi_rad: float
    """Half-width of the rotation window around the guess (rad)."""
    max_reference_points: int
    """Capacity of the reference cloud (points)."""
    max_query_points: int
    """Capacity of the query cloud (points)."""
    extent_m: float
    """Half-size of the reference field around the reference origin (m)."""
    inlier_distance_m: float
    """Distance to the nearest reference point within which a query point is an inlier of the score (m)."""
    min_score: float
    """Advised acceptance threshold on a match's score (inlier fraction, dimensionless, in [0, 1])."""
    correspondence_m: float
    """Gate of the refinement's associations (m)."""
    normal_radius_m: float
    """Radius of a reference point's neighbourhood for its surface model (m)."""
    min_points: int
    """Fewest points in each cloud (points)."""
    max_iterations: int
    """Most Gauss–Newton iterations of the refinement (count)."""
    degeneracy_ratio: float
    """Ratio λ_min/λ_max of the scaled information below which a direction is unobservable (dimensionless)."""
    covariance_inflation: float
    """Factor κ on the covariance of the data, ≥ 1 (dimensionless)."""
    map_sigma_m: float
    """Typical displacement of the parts of a local map relative to its base, per axis, added for both maps (m; 0 = rigid maps)."""
    map_sigma_rad: float
    """Typical rotation of the parts of a local map relative to its base (rad; 0 = rigid)."""
    point_sigma_m: float
    """Standard deviation of a rigid map's point along its surface normal: a larger residual σ counts as map distortion (m)."""
    def __new__(cls, *, resolution_m: float = ..., sigma_m: float = ..., search_xy_m: float = ..., search_phi_rad: float = ..., max_reference_points: int = ..., max_query_points: int = ..., extent_m: float = ..., inlier_distance_m: float = ..., min_score: float = ..., correspondence_m: float = ..., normal_radius_m: float = ..., min_points: int = ..., max_iterations: int = ..., degeneracy_ratio: float = ..., covariance_inflation: float = ..., map_sigma_m: float = ..., map_sigma_rad: float = ..., point_sigma_m: float = ...) -> LoopMatcherConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class HierarchyConfig:
    """Hierarchical SLAM (`fsg_core::global::hierarchy::HierarchyConfig`; Estrada, Neira and Tardós 2005): bounded local EKF maps under a global pose graph with loop closing."""

    enabled: bool
    """Local maps and the global level on (True) or the paper's single EKF map (False)."""
    local_map_travel_m: float
    """A local map closes once the robot has travelled this far in it (m)."""
    local_map_features: int
    """… or once its EKF map holds this many features (count)."""
    turn_scale_sigma: float
    """Heading error of the front end per radian turned in a local map, added to the sequential edge's heading variance (rad/rad, ≥ 0)."""
    cloud_points: int
    """Most points kept in one local map's cloud (points)."""
    cloud_spacing_m: float
    """Along a scan, a point joins the cloud only this far from the last one kept (m)."""
    loop_closure: bool
    """Loop closing between local maps on (True) or only the chain of sequential edges."""
    confirm_window: int
    """Neighbourhood of the confirmation, in maps along the chain (count, ≥ 1)."""
    candidate_radius_m: float
    """Older maps are loop candidates when their cloud's centroid lies this close to the closed map's under the current graph (m)."""
    max_candidates: int
    """Most candidates per closed map, nearest first (count, 1..=16)."""
    candidate_probability: float
    """When no near candidate matches: probability of the χ²₂ gate that admits older maps by the graph's uncertainty (dimensionless, in (0, 1))."""
    wide_candidates: int
    """Most maps searched so per closed map (count; 0 turns that search off)."""
    wide_checks: int
    """Marginal covariances computed per closed map for that search (count)."""
    wide_search_xy_m: float
    """Largest translation half-width of that search (m, per axis)."""
    wide_search_phi_rad: float
    """Largest rotation half-width of that search (rad)."""
    min_separation: int
    """Maps closed just before the current one that are not candidates (count, ≥ 1)."""
    min_score: float
    """Smallest match score (fraction of query points explained) of a loop candidate (dimensionless, in [0, 1])."""
    loop_gate_probability: float
    """Probability of the χ²₃ gate on an optimised loop edge's residual (dimensionless, in (0, 1))."""
    graph: PoseGraphConfig
    """The global level."""
    matcher: LoopMatcherConfig
    """The loop-closure matcher."""
    background: bool
    """Loop search and optimisation on a worker thread (True) or on the scan thread."""
    result_delay_s: float
    """A closing's result takes effect this long after it, in scan time (s, ≥ 0)."""
    def __new__(cls, *, enabled: bool = ..., local_map_travel_m: float = ..., local_map_features: int = ..., turn_scale_sigma: float = ..., cloud_points: int = ..., cloud_spacing_m: float = ..., loop_closure: bool = ..., confirm_window: int = ..., candidate_radius_m: float = ..., max_candidates: int = ..., candidate_probability: float = ..., wide_candidates: int = ..., wide_checks: int = ..., wide_search_xy_m: float = ..., wide_search_phi_rad: float = ..., min_separation: int = ..., min_score: float = ..., loop_gate_probability: float = ..., graph: PoseGraphConfig = ..., matcher: LoopMatcherConfig = ..., background: bool = ..., result_delay_s: float = ...) -> HierarchyConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class PipelineConfig:
    """The whole pipeline (`fsg_core::pipeline::PipelineConfig`)."""

    mode: str
    """The estimator, 'paper' or 'baseline'; with `hierarchy.enabled` it makes `system`."""
    sensor: SensorConfig
    """Sensor model."""
    mount: tuple[float, float, float]
    """Scanner pose in the robot frame (x m, y m, phi rad)."""
    max_beams: int
    """Largest number of beams in a scan."""
    max_segments: int
    """Largest number of segments from one scan."""
    schedule: tuple[str, int] | tuple[str, float] | tuple[str, float, float]
    """Feature scans: ('every', n), ('interval', s) or ('travel', m, rad)."""
    odometry: OdometryNoise
    """Wheel-odometry noise."""
    grid: GridConfig
    """Fuzzy support grid."""
    extractor: ExtractorConfig
    """Segment extraction."""
    wlsm: WlsmConfig
    """WLSM matcher."""
    altodom: AltOdomConfig
    """Alternative odometry."""
    free_space_veto: float
    """Scan matching leaves out beams ending in cells with μ_E at least this (dimensionless; > 1 disables)."""
    ekf: EkfConfig
    """EKF-SLAM."""
    hierarchy: HierarchyConfig
    """Local maps under a global level (hierarchical SLAM); on in the default system."""
    def __new__(cls, *, mode: str = ..., sensor: SensorConfig = ..., mount: tuple[float, float, float] = ..., max_beams: int = ..., max_segments: int = ..., schedule: tuple[str, int] | tuple[str, float] | tuple[str, float, float] = ..., odometry: OdometryNoise = ..., grid: GridConfig = ..., extractor: ExtractorConfig = ..., wlsm: WlsmConfig = ..., altodom: AltOdomConfig = ..., free_space_veto: float = ..., ekf: EkfConfig = ..., hierarchy: HierarchyConfig = ...) -> PipelineConfig: ...
    def validate(self) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...
    @property
    def system(self) -> str: ...
    def to_toml(self) -> str: ...
    @staticmethod
    def from_toml(text: str) -> PipelineConfig: ...
    @staticmethod
    def for_system(name: str) -> PipelineConfig: ...
    @staticmethod
    def paper() -> PipelineConfig: ...
    @staticmethod
    def baseline() -> PipelineConfig: ...
    @staticmethod
    def hierarchical() -> PipelineConfig: ...

@final
class SensorModel:
    """The LMS 200 uncertainty model of the paper, section II."""

    def __new__(
        cls,
        range_mode: str = "8m",
        field_of_view: int = 180,
        resolution: float = 0.5,
        bias_correction: bool = True,
        sigma_phi_deg: float = 0.0083,
        min_range_m: float = 0.05,
        sigma_r_scale: float = 1.0,
    ) -> SensorModel: ...
    @staticmethod
    def from_config(config: SensorConfig) -> SensorModel: ...
    @property
    def config(self) -> SensorConfig: ...
    def bias_m(self, raw_m: float) -> float: ...
    def sigma_r_m(self, raw_m: float) -> float: ...
    @property
    def sigma_phi_rad(self) -> float: ...
    @property
    def beam_count(self) -> int: ...
    def convert(
        self, ranges: npt.NDArray[np.float64], angle_min: float, angle_increment: float
    ) -> tuple[_F64, _F64, npt.NDArray[np.bool_]]: ...

@final
class FuzzyGrid:
    """The local fuzzy support grid: sets E, O, A, I and S over a window that follows the sensor."""

    def __new__(cls, config: Optional[GridConfig] = None) -> FuzzyGrid: ...
    def update(
        self,
        ranges: _Ranges,
        angle_min: float,
        angle_increment: float,
        pose: _Pose,
        sensor: Optional[SensorModel] = None,
    ) -> None: ...
    def sets(self) -> dict[str, _F64]: ...
    @property
    def origin(self) -> Optional[tuple[float, float]]: ...
    @property
    def cell_size(self) -> float: ...
    @property
    def cells_per_side(self) -> int: ...
    @property
    def updates(self) -> int: ...
    def support_at(self, x: float, y: float) -> float: ...
    @property
    def config(self) -> GridConfig: ...
    def clear(self) -> None: ...

@final
class Estimate:
    """The estimate of the robot at one scan."""

    @property
    def index(self) -> int: ...
    @property
    def stamp(self) -> float: ...
    @property
    def feature(self) -> bool: ...
    @property
    def pose(self) -> _F64: ...
    @property
    def covariance(self) -> _F64: ...
    @property
    def local_map(self) -> int: ...
    @property
    def local_pose(self) -> _F64: ...

@final
class EkfStep:
    """What the EKF step of a feature scan did."""

    @property
    def index(self) -> int: ...
    @property
    def stamp(self) -> float: ...
    @property
    def estimation_time_s(self) -> float: ...
    @property
    def wlsm_increments(self) -> int: ...
    @property
    def fallback_increments(self) -> int: ...
    @property
    def extraction(self) -> dict[str, int]: ...
    @property
    def update(self) -> dict[str, Any]: ...
    @property
    def closed_map(self) -> bool: ...

@final
class StepResult:
    """The result of one step."""

    @property
    def estimates(self) -> list[Estimate]: ...
    @property
    def ekf(self) -> Optional[EkfStep]: ...
    @property
    def increment_source(self) -> Optional[str]: ...
    @property
    def closed_map(self) -> Optional[dict[str, Any]]: ...
    def __len__(self) -> int: ...

@final
class Pipeline:
    """The whole SLAM pipeline of the paper (one EKF map, or local maps under a pose graph), or the baseline."""

    def __new__(
        cls, config: Optional[PipelineConfig] = None, mode: Optional[str] = None
    ) -> Pipeline: ...
    def step(
        self,
        ranges: _Ranges,
        angle_min: float,
        angle_increment: float,
        stamp: float,
        odometry: Optional[_Pose] = None,
    ) -> StepResult: ...
    def step_words(
        self, words: npt.NDArray[np.uint16], stamp: float, odometry: Optional[_Pose] = None
    ) -> StepResult: ...
    @overload
    def step_many(
        self,
        scans: _Scans,
        stamps: npt.NDArray[np.float64],
        odometry: Optional[npt.NDArray[np.float64]] = None,
        angle_min: float = 0.0,
        angle_increment: float = 0.0,
        *,
        local: Literal[False] = False,
    ) -> tuple[npt.NDArray[np.uint64], _F64, _F64, int]: ...
    @overload
    def step_many(
        self,
        scans: _Scans,
        stamps: npt.NDArray[np.float64],
        odometry: Optional[npt.NDArray[np.float64]] = None,
        angle_min: float = 0.0,
        angle_increment: float = 0.0,
        *,
        local: Literal[True],
    ) -> tuple[npt.NDArray[np.uint64], _F64, _F64, int, npt.NDArray[np.uint32], _F64]: ...
    def occupancy_grid(self) -> tuple[npt.NDArray[np.int8], tuple[float, float], float]: ...
    def save_map(self, map_dir: Union[str, PathLike[str]]) -> int: ...
    def finish(self) -> Optional[Estimate]: ...
    def map_segments(self) -> tuple[_F64, _F64]: ...
    def smoothed_pose(self, estimate: Estimate) -> _F64: ...
    def smoothed_poses(self, estimates: Sequence[Estimate]) -> _F64: ...
    def to_world(self, local_maps: npt.NDArray[np.int64], local_poses: _F64) -> _F64: ...
    def local_map_bases(self) -> _F64: ...
    def local_map_cloud(self, i: int) -> _F64: ...
    def loop_edges(
        self,
    ) -> tuple[
        npt.NDArray[np.uint64], npt.NDArray[np.uint64], _F64, npt.NDArray[np.bool_], _F64
    ]: ...
    def close_reports(self) -> list[dict[str, Any]]: ...
    def hierarchy_stats(self) -> Optional[dict[str, Any]]: ...
    def last_segments(self) -> tuple[_F64, _F64]: ...
    @property
    def robot(self) -> _F64: ...
    @property
    def scans(self) -> int: ...
    @property
    def config(self) -> PipelineConfig: ...
    def grid(self) -> FuzzyGrid: ...

@final
class LocalizeResult:
    """The result of one scan on the saved map."""

    @property
    def index(self) -> int:
        """Index of the scan (0-based)."""
    @property
    def stamp(self) -> float:
        """Stamp of the scan (s)."""
    @property
    def status(self) -> Literal["lost", "tracking", "relocalized"]:
        """'lost', 'tracking' or 'relocalized'."""
    @property
    def pose(self) -> Optional[_F64]:
        """The robot pose in the map frame, (3,) (x m, y m, phi rad), or None when lost."""
    @property
    def covariance(self) -> _F64:
        """Differential covariance of `pose` (3, 3) (m², m·rad, rad²); zero when lost or coasting."""
    @property
    def matched(self) -> bool:
        """Whether the scan was matched against the map."""
    @property
    def score(self) -> float:
        """Fraction of the scan's points explained by the map at the match, in [0, 1]."""

@final
class Localizer:
    """Tracks the pose on the saved map of a results folder, without changing it; relocalizes over the whole map when it has no pose or is lost."""

    def __new__(
        cls, map_dir: Union[str, PathLike[str]], config: Optional[PipelineConfig] = None
    ) -> Localizer: ...
    def step(
        self,
        ranges: _Ranges,
        angle_min: float,
        angle_increment: float,
        stamp: float,
        odometry: Optional[_Pose] = None,
    ) -> LocalizeResult: ...
    def step_words(
        self, words: npt.NDArray[np.uint16], stamp: float, odometry: Optional[_Pose] = None
    ) -> LocalizeResult: ...
    def set_pose(self, pose: _Pose) -> None: ...
    @property
    def pose(self) -> Optional[_F64]:
        """The pose being tracked (3,) (x m, y m, phi rad), or None when lost."""
    def counts(self) -> dict[str, int]: ...

@final
class Match:
    """The result of a WLSM match."""

    @property
    def displacement(self) -> _F64: ...
    @property
    def covariance(self) -> _F64: ...
    @property
    def raw_covariance(self) -> _F64: ...
    @property
    def iterations(self) -> int: ...
    @property
    def pairs(self) -> int: ...
    @property
    def current_points(self) -> int: ...
    @property
    def mean_chi2(self) -> float: ...
    @property
    def residual_rms_m(self) -> float: ...
    @property
    def converged(self) -> bool: ...
    @property
    def degenerate(self) -> bool: ...
    @property
    def information_ratio(self) -> float: ...

def extract_segments(
    ranges: _Ranges,
    angle_min: float,
    angle_increment: float,
    config: Optional[ExtractorConfig] = None,
    sensor: Optional[SensorModel] = None,
    grid: Optional[FuzzyGrid] = None,
    pose: Optional[_Pose] = None,
) -> tuple[_F64, _F64]: ...
def match_scans(
    reference: _Ranges,
    current: _Ranges,
    angle_min: float,
    angle_increment: float,
    initial_guess: Optional[_Pose] = None,
    config: Optional[WlsmConfig] = None,
    sensor: Optional[SensorModel] = None,
) -> Match: ...

@final
class ScanRecord:
    """One laser scan of a log."""

    @property
    def stamp(self) -> float: ...
    @property
    def fed_stamp(self) -> float: ...
    @property
    def ranges(self) -> npt.NDArray[np.float32]: ...
    @property
    def intensities(self) -> npt.NDArray[np.float32]: ...
    @property
    def angle_min(self) -> float: ...
    @property
    def angle_increment(self) -> float: ...
    @property
    def range_min(self) -> float: ...
    @property
    def range_max(self) -> float: ...
    @property
    def laser_offset(self) -> _F64: ...
    @property
    def odometry(self) -> Optional[_F64]: ...
    @property
    def logged_pose(self) -> Optional[_F64]: ...

@final
class OdomRecord:
    """One odometry record of a log."""

    @property
    def stamp(self) -> float: ...
    @property
    def pose(self) -> _F64: ...
    @property
    def tv(self) -> Optional[float]: ...
    @property
    def rv(self) -> Optional[float]: ...

@final
class LogReader:
    """An iterator over the records of a log: ScanRecord and OdomRecord, in file order."""

    def __iter__(self) -> Iterator[Union[ScanRecord, OdomRecord]]: ...
    def __next__(self) -> Union[ScanRecord, OdomRecord]: ...
    @property
    def skipped(self) -> int: ...
    def summary(self) -> dict[str, Any]: ...

def read_log(path: _Path, skip_errors: bool = True) -> LogReader: ...

@final
class ScanReader:
    """An iterator over the scans of a log with their odometry and `fed_stamp`, by the reader
    chain of `fsg-cli replay` (`fsg_io::prepare::LogScans`)."""

    def __iter__(self) -> Iterator[ScanRecord]: ...
    def __next__(self) -> ScanRecord: ...
    @property
    def skipped(self) -> int: ...
    def input_report(self) -> dict[str, int]: ...

def read_scans(path: _Path, skip_errors: bool = True) -> ScanReader: ...

@final
class PreparedLog:
    """A log made ready for `Pipeline.step` as `fsg-cli replay` makes it (`fsg_io::prepare`)."""

    def __iter__(self) -> PreparedLog: ...
    def __next__(self) -> ScanRecord: ...
    @property
    def path(self) -> str: ...
    @property
    def config(self) -> PipelineConfig: ...
    @property
    def inference(self) -> RangeModeInference: ...
    @property
    def scan_rate_hz(self) -> float: ...
    @property
    def skipped(self) -> int: ...
    def input_report(self) -> dict[str, int]: ...

def prepare_log(
    path: _Path,
    mode: Optional[str] = None,
    lidar_only: bool = False,
    range_mode: Optional[str] = None,
    feature_every: int = 10,
    skip_errors: bool = True,
) -> PreparedLog: ...
def range_mode_covering(limit_m: float) -> str: ...
def scan_rate_hz(stamps: npt.NDArray[np.float64]) -> float: ...

RANGE_PROBE_SCANS: int

@final
class RangeModeInference:
    """What the range-mode inference found in the first scans of a log."""

    @property
    def mode(self) -> str: ...
    @property
    def no_return_m(self) -> Optional[float]: ...
    @property
    def basis(self) -> str: ...
    @property
    def reason(self) -> str: ...
    @property
    def probe_scans(self) -> int: ...
    def apply(
        self, ranges: npt.NDArray[np.float32], range_mode: Optional[str] = None
    ) -> npt.NDArray[np.float32]: ...

def infer_range_mode(scans: Sequence[ScanRecord]) -> RangeModeInference: ...
def measure_range_noise(
    scans: Sequence[ScanRecord],
    config: PipelineConfig,
    range_mode: Optional[RangeModeInference] = None,
    lidar_only: bool = False,
) -> float: ...

NOISE_PROBE_SCANS: int

def relations_error(
    relations_path: _Path,
    stamps: npt.NDArray[np.float64],
    poses: npt.NDArray[np.float64],
    tolerance_s: float = 0.001,
) -> dict[str, Any]: ...
def write_tum(path: _Path, stamps: npt.NDArray[np.float64], poses: npt.NDArray[np.float64]) -> None: ...
def read_tum(path: _Path) -> tuple[_F64, _F64]: ...
def write_mcap_scans(
    path: _Path, scans: Sequence[ScanRecord], topic: str = "/scan", frame_id: str = "laser"
) -> None: ...

@final
class Frame:
    """One simulated scan with its ground truth."""

    @property
    def index(self) -> int: ...
    @property
    def stamp(self) -> float: ...
    @property
    def words(self) -> npt.NDArray[np.uint16]: ...
    @property
    def true_pose(self) -> _F64: ...
    @property
    def odometry(self) -> _F64: ...
    @property
    def labels(self) -> npt.NDArray[np.int8]: ...

@final
class Simulation:
    """A deterministic simulation of a preset scenario; iterate it for its frames."""

    def __iter__(self) -> Iterator[Frame]: ...
    def __next__(self) -> Frame: ...
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def frame_count(self) -> int: ...
    @property
    def scan_rate_hz(self) -> float: ...
    @property
    def sensor(self) -> SensorConfig: ...
    def walls(self) -> _F64: ...
    def pipeline_config(self, mode: Optional[str] = None) -> PipelineConfig: ...

def scenarios() -> list[str]: ...
def simulate(scenario: str, seed: int = 1) -> Simulation: ...
