//! Configuration objects mirroring the Rust ones field by field: `#[pyclass]`es with a getter
//! and a setter per field, keyword construction, `validate()` and `to_dict()`. The Rust struct
//! literal in each `to_rust` lists every field, so a field added in fsg-core fails to compile
//! here until it is mirrored.

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use fsg_core::ekf::{EkfConfig, FeatureValidation};
use fsg_core::frontend::cluster::ClusterConfig;
use fsg_core::frontend::grid::GridConfig;
use fsg_core::frontend::iepf::{SplitConfig, SplitMethod};
use fsg_core::frontend::linefit::FitConfig;
use fsg_core::frontend::ExtractorConfig;
use fsg_core::global::graph::PoseGraphConfig;
use fsg_core::global::hierarchy::HierarchyConfig;
use fsg_core::matching::correlative::LoopMatcherConfig;
use fsg_core::matching::wlsm::{CorrespondenceModel, WlsmConfig};
use fsg_core::odometry::altodom::{AltOdomConfig, LidarOnlyGuess};
use fsg_core::odometry::wheel::OdometryNoise;
use fsg_core::pipeline::{FeatureSchedule, Mode, PipelineConfig};
use fsg_core::sensor::{BiasCorrection, FieldOfView, RangeMode, Resolution, SensorConfig, Variant};
use fsg_core::{Pose2, System};

use crate::errors::config_err;

#[macro_use]
mod mirror;
use mirror::Mirror;

/// Every value of a configuration whose fields are all enums is valid.
fn always_valid<T>(_: &T) -> Result<(), fsg_core::ConfigError> {
    Ok(())
}

config_class! {
    /// The LMS 200 variant: field of view (deg) and angular resolution (deg).
    PyVariant = "Variant" mirrors Variant, validate |v| always_valid(&v);
    {
        /// Field of view: 100 or 180 (deg).
        field_of_view: FieldOfView,
        /// Angular resolution: 1, 0.5 or 0.25 (deg).
        resolution: Resolution,
    }
}

config_class! {
    /// Sensor model parameters (paper §II; `fsg_core::sensor::SensorConfig`).
    PySensorConfig = "SensorConfig" mirrors SensorConfig, validate |v| v.validate();
    {
        /// Range mode: '8m', '16m', '32m' (mm units) or '80m' (cm units).
        range_mode: RangeMode,
        /// Field of view and resolution.
        variant: Variant,
        /// Range bias correction of eq. (1): 'paper' or 'none'.
        bias: BiasCorrection,
        /// Bearing standard deviation σ_φ (deg).
        sigma_phi_deg: f64,
        /// Shortest valid range (m).
        min_range_m: f64,
        /// Scale of the range standard deviation of eq. (3) (dimensionless).
        sigma_r_scale: f64,
    }
}

config_class! {
    /// Wheel-odometry noise (`fsg_core::odometry::wheel::OdometryNoise`).
    PyOdometryNoise = "OdometryNoise" mirrors OdometryNoise, validate |v| v.validate();
    {
        /// Right-wheel travel variance per metre travelled (m²/m).
        k_r: f64,
        /// Left-wheel travel variance per metre travelled (m²/m).
        k_l: f64,
        /// Nominal wheelbase (m).
        wheelbase_m: f64,
    }
}

config_class! {
    /// Fuzzy support grid (`fsg_core::frontend::grid::GridConfig`, paper §III).
    PyGridConfig = "GridConfig" mirrors GridConfig, validate |v| v.validate();
    {
        /// Cell size (m).
        cell_size_m: f64,
        /// Half the side of the square window around the sensor (m).
        half_extent_m: f64,
        /// Dombi union parameter λ (dimensionless); `lambda_` in Python (a keyword).
        lambda as "lambda_": f64,
        /// Height k_O of one reading's occupancy, per update (dimensionless, in (0, 1)).
        k_occupied: f64,
        /// Height k_E of one reading's emptiness, per update (dimensionless, in (0, 1)).
        k_empty: f64,
        /// Band b of the range uncertainty (in σ_r; dimensionless).
        sigma_band: f64,
        /// Largest incidence angle φ_i (deg).
        phi_i_max_deg: f64,
        /// Beam footprint width as a multiple of the scan's angular step (dimensionless).
        beam_width_factor: f64,
        /// Range up to which a no-return beam marks cells empty (m).
        no_return_range_m: f64,
        /// Decay factor of the stored evidence per update (dimensionless, in (0, 1]).
        decay: f64,
    }

    /// The configuration with its per-update evidence scaled from 37.54 Hz to `rate_hz` (Hz).
    fn scaled_to_rate(&self, py: Python<'_>, rate_hz: f64) -> PyResult<Self> {
        PyGridConfig::from_rust(py, &self.to_rust(py)?.scaled_to_rate(rate_hz))
    }
}

config_class! {
    /// Clustering of the supported points (`fsg_core::frontend::cluster::ClusterConfig`).
    PyClusterConfig = "ClusterConfig" mirrors ClusterConfig, validate |v| v.validate();
    {
        /// Largest incidence angle of a valid reading φ_i,max (deg).
        phi_i_max_deg: f64,
        /// Width of the range band (in σ_r; dimensionless).
        sigma_band: f64,
        /// Smallest group kept (points).
        min_points: usize,
        /// Most removed beams between two retained neighbours that the band bridges (beams).
        max_skipped: usize,
    }
}

config_class! {
    /// Splitting of clusters into lines (`fsg_core::frontend::iepf::SplitConfig`).
    PySplitConfig = "SplitConfig" mirrors SplitConfig, validate |v| v.validate();
    {
        /// 'iepf' (the paper's) or 'split-and-merge' (the baseline's).
        method: SplitMethod,
        /// Split threshold in normal standard deviations of the farthest point (dimensionless).
        k_sigma: f64,
        /// Floor of the split threshold d_min (m).
        min_distance_m: f64,
        /// Probability of the χ² merge gate, 2 dof (dimensionless).
        merge_probability: f64,
        /// Smallest segment kept (points).
        min_points: usize,
        /// Shortest segment kept (m).
        min_length_m: f64,
    }
}

config_class! {
    /// Weighted line fit (`fsg_core::frontend::linefit::FitConfig`).
    PyFitConfig = "FitConfig" mirrors FitConfig, validate |v| v.validate();
    {
        /// Most reweighting iterations (count).
        max_iterations: u32,
        /// Convergence tolerance on the change of the normal angle α (rad).
        tolerance_rad: f64,
    }
}

config_class! {
    /// Segment extraction (`fsg_core::frontend::ExtractorConfig`).
    PyExtractorConfig = "ExtractorConfig" mirrors ExtractorConfig, validate |v| v.validate();
    {
        /// Keep only points supported by the grid (paper mode).
        use_support: bool,
        /// Support threshold τ on μ_S (dimensionless, in [0, 1]).
        support_threshold: f64,
        /// Clustering.
        cluster: ClusterConfig,
        /// Splitting.
        split: SplitConfig,
        /// Line fit.
        fit: FitConfig,
    }

    /// The baseline's extraction (split-and-merge on raw scans).
    #[staticmethod]
    fn baseline(py: Python<'_>) -> PyResult<Self> {
        PyExtractorConfig::from_rust(py, &ExtractorConfig::baseline())
    }
}

config_class! {
    /// WLSM scan matching (`fsg_core::matching::wlsm::WlsmConfig`, paper §IV).
    PyWlsmConfig = "WlsmConfig" mirrors WlsmConfig, validate |v| v.validate();
    {
        /// Correspondence weights: 'point-to-line' or 'uniform'.
        model: CorrespondenceModel,
        /// Most Gauss–Newton iterations (count).
        max_iterations: u32,
        /// Convergence threshold on the translation step (m).
        tolerance_translation_m: f64,
        /// Convergence threshold on the rotation step (rad).
        tolerance_rotation_rad: f64,
        /// Convergence threshold on the Mahalanobis length of the step (standard deviations).
        tolerance_mahalanobis: f64,
        /// Iterations at the final gate after which the pairs are frozen (count).
        freeze_after: u32,
        /// Initial correspondence gate (m).
        gate_initial_m: f64,
        /// Final correspondence gate (m).
        gate_final_m: f64,
        /// Factor by which the gate shrinks per iteration, in (0, 1] (dimensionless).
        gate_shrink: f64,
        /// Use every n-th current point while the gate shrinks (count).
        coarse_stride: usize,
        /// Probability of the χ² gate on a pair's normalised residual; 0 disables it (dimensionless).
        chi2_gate_probability: f64,
        /// Absolute part of the largest gap joined into a reference polyline (m).
        gap_absolute_m: f64,
        /// Range-proportional part of the gap, in point spacings r·δθ (dimensionless).
        gap_relative: f64,
        /// Arc length over which the surface tangent is fitted; 0 uses the segment (m).
        tangent_window_m: f64,
        /// Smallest number of valid points in either scan (count).
        min_points: usize,
        /// Smallest number of accepted pairs (count).
        min_pairs: usize,
        /// Factor applied to the match covariance (dimensionless).
        covariance_inflation: f64,
        /// Ratio λ_min/λ_max below which a direction is unobservable (dimensionless).
        degeneracy_ratio: f64,
        /// Smallest standard deviation along an unobservable direction (m).
        degenerate_sigma_m: f64,
    }
}

config_class! {
    /// Alternative odometry (`fsg_core::odometry::altodom::AltOdomConfig`).
    PyAltOdomConfig = "AltOdomConfig" mirrors AltOdomConfig, validate |v| v.validate();
    {
        /// Fuse a degenerate match with the wheel increment instead of replacing it (lidar-only:
        /// with the constant-increment guess after a good match).
        fuse_degenerate: bool,
        /// Smallest ratio of pairs to valid current points of a usable match (dimensionless).
        min_overlap: f64,
        /// Largest mean χ² per degree of freedom of a usable match (dimensionless).
        max_mean_chi2: f64,
        /// Largest speed trusted for the motion correction (m/s).
        deskew_max_speed_m_s: f64,
        /// Largest turn rate trusted for the motion correction (rad/s).
        deskew_max_rate_rad_s: f64,
        /// Initial guess without wheel odometry: 'constant-increment', 'constant-velocity' or 'identity'.
        lidar_only_guess: LidarOnlyGuess,
        /// Standard deviation of the lidar-only prior per translation component (m).
        prior_sigma_m: f64,
        /// Standard deviation of the lidar-only prior on the rotation (rad).
        prior_sigma_rad: f64,
        /// RMS acceleration of the feature-scan bridge (m/s²).
        bridge_accel_m_s2: f64,
        /// RMS angular acceleration of the bridge (rad/s²).
        bridge_accel_rad_s2: f64,
        /// Largest distance of a match's increment from the guessed one (m).
        max_jump_m: f64,
        /// Probability of the re-keying cross-check; 0 disables it (dimensionless).
        cross_check_probability: f64,
        /// Distance from the keyframe beyond which a new keyframe is taken (m; 0: every scan).
        keyframe_translation_m: f64,
        /// Rotation from the keyframe beyond which a new keyframe is taken (rad).
        keyframe_rotation_rad: f64,
        /// Smallest pair ratio for keeping the keyframe (dimensionless).
        keyframe_min_overlap: f64,
        /// Match against a local map of two keyframes.
        local_map: bool,
        /// Without wheels, recover untrusted matches with a correlative search.
        lidar_only_recovery: bool,
        /// Half-width of the recovery's translation window (m).
        recovery_search_m: f64,
        /// Half-width of the recovery's rotation window (rad).
        recovery_search_rad: f64,
    }
}

config_class! {
    /// EKF-SLAM (`fsg_core::ekf::EkfConfig`, paper §V).
    PyEkfConfig = "EkfConfig" mirrors EkfConfig, validate |v| v.validate();
    {
        /// Most map features (count).
        capacity: usize,
        /// Most observed segments per update (count).
        max_observations: usize,
        /// Probability of the individual-compatibility χ²₂ gate (dimensionless).
        ic_probability: f64,
        /// Probability of the joint-compatibility gate (dimensionless).
        jc_probability: f64,
        /// Tolerance of the extent overlap test (m).
        overlap_tolerance_m: f64,
        /// Largest relative orientation of a compatible pair (rad).
        max_relative_angle_rad: f64,
        /// IC candidates kept per observation (count).
        max_candidates: usize,
        /// JCBB node budget per update (count).
        jcbb_node_budget: u64,
        /// New features: 'off' or ('tentative', confirm_after, max_age) (EKF steps).
        validation: FeatureValidation,
        /// Whether an ambiguous observation (IC-compatible, left unpaired) becomes a new feature.
        augment_ambiguous: bool,
        /// Translation σ of the prediction-fault hypothesis (m; 0 with fault_sigma_rad = off).
        fault_sigma_m: f64,
        /// Heading σ of the prediction-fault hypothesis (rad).
        fault_sigma_rad: f64,
        /// Extra pairings the fault hypothesis needs to be accepted (count).
        fault_min_gain: usize,
        /// Misses in view after which a never re-observed feature is removed (EKF steps;
        /// 0 = off).
        prune_missed_after: u32,
        /// Range within which a feature counts as in view for pruning (m).
        visibility_range_m: f64,
    }
}

config_class! {
    /// The global level's pose graph (`fsg_core::global::graph::PoseGraphConfig`): SE(2) nodes at the
    /// local-map bases, Gauss–Newton/Levenberg–Marquardt with a Cauchy kernel on loop edges.
    PyPoseGraphConfig = "PoseGraphConfig" mirrors PoseGraphConfig, validate |v| v.validate();
    {
        /// Capacity in nodes, node 0 the gauge (count, 1..=2048); the dense normal matrix takes
        /// 9.4 MB at 512 nodes.
        max_nodes: usize,
        /// Capacity in edges (count, ≥ 1).
        max_edges: usize,
        /// Gauss–Newton / Levenberg–Marquardt iterations per optimisation (count, ≥ 1).
        max_iterations: u32,
        /// Width c of the Cauchy kernel on an edge's Mahalanobis distance (standard deviations,
        /// dimensionless; 0 = plain least squares).
        robust_kernel: f64,
        /// Whether the robust kernel also applies to the sequential edges.
        robust_sequential: bool,
        /// Convergence threshold on the step (m, rad) and the relative cost change
        /// (dimensionless).
        tolerance: f64,
    }
}

config_class! {
    /// Loop-closure matching between local maps (`fsg_core::matching::correlative::LoopMatcherConfig`):
    /// correlative branch-and-bound search over a likelihood field, point-to-line refinement.
    PyLoopMatcherConfig = "LoopMatcherConfig" mirrors LoopMatcherConfig, validate |v| v.validate();
    {
        /// Fine cell size of the likelihood field and of the translation search (m).
        resolution_m: f64,
        /// Width σ of the Gaussian likelihood field (m).
        sigma_m: f64,
        /// Half-width of the translation window around the guess, per axis (m).
        search_xy_m: f64,
        /// Half-width of the rotation window around the guess (rad).
        search_phi_rad: f64,
        /// Capacity of the reference cloud (points).
        max_reference_points: usize,
        /// Capacity of the query cloud (points).
        max_query_points: usize,
        /// Half-size of the reference field around the reference origin (m).
        extent_m: f64,
        /// Distance to the nearest reference point within which a query point is an inlier of
        /// the score (m).
        inlier_distance_m: f64,
        /// Advised acceptance threshold on a match's score (inlier fraction, dimensionless, in
        /// [0, 1]).
        min_score: f64,
        /// Gate of the refinement's associations (m).
        correspondence_m: f64,
        /// Radius of a reference point's neighbourhood for its surface model (m).
        normal_radius_m: f64,
        /// Fewest points in each cloud (points).
        min_points: usize,
        /// Most Gauss–Newton iterations of the refinement (count).
        max_iterations: usize,
        /// Ratio λ_min/λ_max of the scaled information below which a direction is
        /// unobservable (dimensionless).
        degeneracy_ratio: f64,
        /// Factor κ on the covariance of the data, ≥ 1 (dimensionless).
        covariance_inflation: f64,
        /// Typical displacement of the parts of a local map relative to its base, per axis,
        /// added for both maps (m; 0 = rigid maps).
        map_sigma_m: f64,
        /// Typical rotation of the parts of a local map relative to its base (rad; 0 = rigid).
        map_sigma_rad: f64,
        /// Standard deviation of a rigid map's point along its surface normal: a larger
        /// residual σ counts as map distortion (m).
        point_sigma_m: f64,
    }
}

config_class! {
    /// Hierarchical SLAM (`fsg_core::global::hierarchy::HierarchyConfig`; Estrada, Neira and Tardós
    /// 2005): bounded local EKF maps under a global pose graph with loop closing.
    PyHierarchyConfig = "HierarchyConfig" mirrors HierarchyConfig, validate |v| v.validate();
    {
        /// Local maps and the global level on (True) or the paper's single EKF map (False).
        enabled: bool,
        /// A local map closes once the robot has travelled this far in it (m).
        local_map_travel_m: f64,
        /// … or once its EKF map holds this many features (count).
        local_map_features: usize,
        /// Heading error of the front end per radian turned in a local map, added to the
        /// sequential edge's heading variance (rad/rad, ≥ 0).
        turn_scale_sigma: f64,
        /// Most points kept in one local map's cloud (points).
        cloud_points: usize,
        /// Along a scan, a point joins the cloud only this far from the last one kept (m).
        cloud_spacing_m: f64,
        /// Loop closing between local maps on (True) or only the chain of sequential edges.
        loop_closure: bool,
        /// Neighbourhood of the confirmation, in maps along the chain (count, ≥ 1).
        confirm_window: usize,
        /// Older maps are loop candidates when their cloud's centroid lies this close to the
        /// closed map's under the current graph (m).
        candidate_radius_m: f64,
        /// Most candidates per closed map, nearest first (count, 1..=16).
        max_candidates: usize,
        /// When no near candidate matches: probability of the χ²₂ gate that admits older maps
        /// by the graph's uncertainty (dimensionless, in (0, 1)).
        candidate_probability: f64,
        /// Most maps searched so per closed map (count; 0 turns that search off).
        wide_candidates: usize,
        /// Marginal covariances computed per closed map for that search (count).
        wide_checks: usize,
        /// Largest translation half-width of that search (m, per axis).
        wide_search_xy_m: f64,
        /// Largest rotation half-width of that search (rad).
        wide_search_phi_rad: f64,
        /// Maps closed just before the current one that are not candidates (count, ≥ 1).
        min_separation: usize,
        /// Smallest match score (fraction of query points explained) of a loop candidate
        /// (dimensionless, in [0, 1]).
        min_score: f64,
        /// Probability of the χ²₃ gate on an optimised loop edge's residual (dimensionless,
        /// in (0, 1)).
        loop_gate_probability: f64,
        /// The global level.
        graph: PoseGraphConfig,
        /// The loop-closure matcher.
        matcher: LoopMatcherConfig,
        /// Loop search and optimisation on a worker thread (True) or on the scan thread.
        background: bool,
        /// A closing's result takes effect this long after it, in scan time (s, ≥ 0).
        result_delay_s: f64,
    }
}

config_class! {
    /// The whole pipeline (`fsg_core::pipeline::PipelineConfig`).
    PyPipelineConfig = "PipelineConfig" mirrors PipelineConfig, validate |v| v.validate();
    {
        /// The estimator, 'paper' or 'baseline'; with `hierarchy.enabled` it makes `system`.
        mode: Mode,
        /// Sensor model.
        sensor: SensorConfig,
        /// Scanner pose in the robot frame (x m, y m, phi rad).
        mount: Pose2,
        /// Largest number of beams in a scan.
        max_beams: usize,
        /// Largest number of segments from one scan.
        max_segments: usize,
        /// Feature scans: ('every', n), ('interval', s) or ('travel', m, rad).
        schedule: FeatureSchedule,
        /// Wheel-odometry noise.
        odometry: OdometryNoise,
        /// Fuzzy support grid.
        grid: GridConfig,
        /// Segment extraction.
        extractor: ExtractorConfig,
        /// WLSM matcher.
        wlsm: WlsmConfig,
        /// Alternative odometry.
        altodom: AltOdomConfig,
        /// Scan matching leaves out beams ending in cells with μ_E at least this
        /// (dimensionless; > 1 disables).
        free_space_veto: f64,
        /// EKF-SLAM.
        ekf: EkfConfig,
        /// Local maps under a global level (hierarchical SLAM); on in the default system.
        hierarchy: HierarchyConfig,
    }

    /// The configuration of the system `name` names with its defaults: 'hierarchical' (the
    /// default, as `PipelineConfig()`: local maps under a pose graph with loop closing),
    /// 'paper' (one EKF map) or 'baseline' (`SYSTEMS`).
    #[staticmethod]
    fn for_system(py: Python<'_>, name: &str) -> PyResult<Self> {
        PyPipelineConfig::from_rust(py, &PipelineConfig::for_system(parse_system(name)?))
    }

    /// `for_system('paper')`: the paper's system, one EKF map.
    #[staticmethod]
    fn paper(py: Python<'_>) -> PyResult<Self> {
        PyPipelineConfig::from_rust(py, &PipelineConfig::paper())
    }

    /// `for_system('baseline')`: split-and-merge on raw scans and wheel odometry.
    #[staticmethod]
    fn baseline(py: Python<'_>) -> PyResult<Self> {
        PyPipelineConfig::from_rust(py, &PipelineConfig::baseline())
    }

    /// `for_system('hierarchical')`: the default system.
    #[staticmethod]
    fn hierarchical(py: Python<'_>) -> PyResult<Self> {
        PyPipelineConfig::from_rust(py, &PipelineConfig::hierarchical())
    }

    /// The configuration as TOML text: fsg-core's serde form, the file `fsg-cli config` prints
    /// and `fsg-cli ... --config` loads (without its comments), with the enum names of that
    /// file (`mode = "paper"`, `method = "split_and_merge"`).
    fn to_toml(&self, py: Python<'_>) -> PyResult<String> {
        toml::to_string(&self.to_rust(py)?)
            .map_err(|e| PyValueError::new_err(format!("configuration to TOML: {e}")))
    }

    /// A configuration from TOML text, as `fsg-cli ... --config` reads it: a missing key takes
    /// the default system's value, an unknown key or a value of the wrong type is a ValueError
    /// naming it, a value out of its domain a ConfigError.
    #[staticmethod]
    fn from_toml(py: Python<'_>, text: &str) -> PyResult<Self> {
        let c: PipelineConfig = toml::from_str(text)
            .map_err(|e| PyValueError::new_err(format!("configuration TOML: {e}")))?;
        c.validate().map_err(config_err)?;
        PyPipelineConfig::from_rust(py, &c)
    }

    /// The system this configuration runs ('hierarchical', 'paper' or 'baseline'): its `mode`
    /// with `hierarchy.enabled`.
    #[getter]
    fn system(&self, py: Python<'_>) -> PyResult<&'static str> {
        Ok(self.to_rust(py)?.system().name())
    }
}

/// Registers the configuration classes.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyVariant>()?;
    m.add_class::<PySensorConfig>()?;
    m.add_class::<PyOdometryNoise>()?;
    m.add_class::<PyGridConfig>()?;
    m.add_class::<PyClusterConfig>()?;
    m.add_class::<PySplitConfig>()?;
    m.add_class::<PyFitConfig>()?;
    m.add_class::<PyExtractorConfig>()?;
    m.add_class::<PyWlsmConfig>()?;
    m.add_class::<PyAltOdomConfig>()?;
    m.add_class::<PyEkfConfig>()?;
    m.add_class::<PyPoseGraphConfig>()?;
    m.add_class::<PyLoopMatcherConfig>()?;
    m.add_class::<PyHierarchyConfig>()?;
    m.add_class::<PyPipelineConfig>()?;
    Ok(())
}

/// The system `name` names, or a ValueError listing the systems.
pub(crate) fn parse_system(name: &str) -> PyResult<System> {
    name.parse()
        .map_err(|e: fsg_core::UnknownSystem| PyValueError::new_err(e.to_string()))
}
