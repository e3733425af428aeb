"""Type stubs of mimu._mimu, the compiled core (see help(mimu) and docs/python.md).

Arrays are numpy float64 unless noted: gyr/acc/mag (N, 3) in rad/s, m/s^2,
uT; quaternions (N, 4) [w, x, y, z], sensor frame relative to ENU; times (N,)
in seconds (float) or nanoseconds (int64).
"""

from os import PathLike
from typing import Any, Dict, List, Optional, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike
Path = Union[str, "PathLike[str]"]

__version__: str
FLAGS: Dict[str, int]
"""Per-sample flag bits by name (bad_time, bad_gyr, ..., mag_rejected, rest ...)."""

class ParamError(ValueError):
    """Unknown filter, or an unknown or mistyped parameter (the message names it)."""

class IoError(OSError):
    """A problem with a file; the message names the file and dataset/line/column."""

# Filters -------------------------------------------------------------------

# The parameter files' fields, one TypedDict per table (docs/params.md); any
# subset may be given.
# begin: mimu params --python-stub
AdaptiveVarianceParams = TypedDict(
    "AdaptiveVarianceParams",
    {"variance": float, "scale": float, "threshold": float},
    total=False,
)
RobustParams = TypedDict(
    "RobustParams",
    {
        "use_magnetometer": bool,
        "tau_acc": float,
        "acc_butterworth": bool,
        "tau_mag": float,
        "acc_reject": float,
        "bias_at_rest": bool,
        "bias_in_motion": bool,
        "bias_sigma_init_dps": float,
        "bias_drift_dps": float,
        "bias_motion_noise": float,
        "bias_motion_rate_dps": float,
        "bias_rest_noise": float,
        "bias_tau_lp": float,
        "bias_motion_heading": bool,
        "bias_max_dps": float,
        "rest_gyr_threshold_dps": float,
        "rest_acc_threshold": float,
        "rest_tau_lp": float,
        "rest_min_duration_s": float,
        "mag_rejection": bool,
        "mag_norm_threshold": float,
        "mag_dip_threshold_deg": float,
        "mag_innovation_threshold_deg": float,
        "mag_ref_tau": float,
        "mag_ref_learn_s": float,
        "mag_min_undisturbed_s": float,
        "mag_max_rejection_s": float,
        "mag_new_field_tau": float,
        "mag_fast_tau": float,
        "mag_fast_duration_s": float,
        "mag_confidence_norm": float,
        "mag_confidence_dip_deg": float,
        "start_from_first_sample": bool,
        "stance_update": bool,
        "stance_gyr_threshold_dps": float,
        "stance_acc_threshold": float,
        "stance_min_duration_s": float,
        "stance_tau": float,
    },
    total=False,
)
Ekf2Params = TypedDict(
    "Ekf2Params",
    {
        "q": AdaptiveVarianceParams,
        "ra_init": AdaptiveVarianceParams,
        "ra": AdaptiveVarianceParams,
        "rm_init": AdaptiveVarianceParams,
        "rm_residual": AdaptiveVarianceParams,
        "rm_inclination": AdaptiveVarianceParams,
        "rm_limit": float,
        "p0": float,
        "init_duration_s": float,
        "start_from_first_sample": bool,
    },
    total=False,
)
Ekf1Params = TypedDict(
    "Ekf1Params",
    {
        "q_variance": float,
        "ra_variance": float,
        "rm_variance": float,
        "p0": float,
        "init_duration_s": float,
        "start_from_first_sample": bool,
    },
    total=False,
)
MadgwickParams = TypedDict(
    "MadgwickParams",
    {
        "beta": float,
        "original_form": bool,
        "start_from_first_sample": bool,
        "broad_start": bool,
    },
    total=False,
)
MahonyParams = TypedDict(
    "MahonyParams",
    {
        "kp": float,
        "ki": float,
        "start_from_first_sample": bool,
        "broad_start": bool,
    },
    total=False,
)
GyroBiasParams = TypedDict(
    "GyroBiasParams",
    {
        "max_duration_s": float,
        "min_duration_s": float,
        "gyr_threshold": float,
        "acc_threshold": float,
        "motion_samples": int,
    },
    total=False,
)
# end: mimu params

def filter_names() -> List[str]: ...
def default_params(name: str) -> Dict[str, Any]: ...
def describe_params(name: str) -> List[Dict[str, Any]]:
    """The rows of a parameter table: name, type, default, bound, unit, doc."""
def uses_static_gyro_bias_by_default(name: str) -> bool: ...

class Filter:
    """A registry filter: robust, ekf2, ekf1, madgwick, mahony."""

    def __init__(
        self,
        name: str = "robust",
        params: Optional[Dict[str, Any]] = None,
        *,
        static_gyro_bias: Optional[bool] = None,
        repeated_mag_as_missing: Optional[bool] = None,
    ) -> None: ...
    def reset(self) -> None: ...
    def update(
        self,
        gyr: ArrayLike,
        acc: ArrayLike,
        mag: Optional[ArrayLike] = None,
        *,
        t: Optional[float] = None,
        t_ns: Optional[int] = None,
    ) -> Array:
        """One step; returns the quaternion (4,) after it."""
    def update_batch(
        self, t: ArrayLike, gyr: ArrayLike, acc: ArrayLike, mag: Optional[ArrayLike] = None
    ) -> Tuple[Array, npt.NDArray[np.uint32]]:
        """N steps; returns (quat (N, 4), flags (N,) uint32)."""
    @property
    def quaternion(self) -> Array: ...
    @property
    def flags(self) -> int: ...
    @property
    def initialised(self) -> bool: ...
    @property
    def name(self) -> str: ...
    @property
    def params(self) -> Dict[str, Any]: ...
    @property
    def state(self) -> Dict[str, Any]:
        """Internal state: bias, learned field (robust), adaptive variances (EKFs) ..."""

# Recordings, estimates, files ----------------------------------------------

class Recording:
    def __init__(
        self,
        gyr: ArrayLike,
        acc: ArrayLike,
        mag: Optional[ArrayLike] = None,
        time: Optional[ArrayLike] = None,
        sampling_rate_hz: float = 0.0,
        ref_quat: Optional[ArrayLike] = None,
        movement: Optional[ArrayLike] = None,
        info: str = "",
    ) -> None: ...
    source: str
    info: str
    sampling_rate_hz: float
    @property
    def time_ns(self) -> npt.NDArray[np.int64]: ...
    @property
    def time_s(self) -> Array: ...
    @property
    def gyr(self) -> Array: ...
    @property
    def acc(self) -> Array: ...
    @property
    def mag(self) -> Array: ...
    @property
    def ref_quat(self) -> Optional[Array]: ...
    @property
    def movement(self) -> Optional[npt.NDArray[np.uint8]]: ...
    def __len__(self) -> int: ...

class Estimates:
    def __init__(
        self,
        time: ArrayLike,
        quat: ArrayLike,
        flags: Optional[ArrayLike] = None,
        filter: str = "",
        frame: str = "enu",
    ) -> None: ...
    filter: str
    frame: str
    @property
    def time_ns(self) -> npt.NDArray[np.int64]: ...
    @property
    def time_s(self) -> Array: ...
    @property
    def quat(self) -> Array: ...
    @property
    def euler_zxy(self) -> Array: ...
    @property
    def flags(self) -> npt.NDArray[np.uint32]: ...
    def __len__(self) -> int: ...

def read_recording(path: str) -> Recording: ...
def read_broad_hdf5(path: str) -> Recording: ...
def read_csv(path: str) -> Recording: ...
def write_recording(path: str, recording: Recording) -> None: ...
def write_estimates(path: str, estimates: Estimates) -> None: ...
def write_opensense_sto(
    path: Path, time_s: ArrayLike, quats: Dict[str, ArrayLike], rate_hz: float
) -> None: ...
def read_opensense_sto(path: Path) -> Dict[str, Any]:
    """{'rate_hz': float, 'time_s': (N,), 'quats': {name: (N, 4)}}"""

# Offline chain and metrics --------------------------------------------------

def run_filter(
    recording: Recording,
    filter: str = "robust",
    params: Optional[Dict[str, Any]] = None,
    *,
    static_gyro_bias: Optional[bool] = None,
    gyro_bias_params: Optional[Dict[str, Any]] = None,
    single_precision: bool = False,
    use_magnetometer: bool = True,
    repeated_mag_as_missing: Optional[bool] = None,
    calibration: Optional[NodeCalibration] = None,
    offline: bool = False,
    frame: str = "enu",
) -> Estimates: ...

class BroadErrors:
    total_rmse_deg: float
    heading_rmse_deg: float
    inclination_rmse_deg: float
    samples: int

def error_angles(q_est: ArrayLike, q_ref: ArrayLike) -> Array:
    """(N, 3): total, heading, inclination error in degrees."""
def broad_errors(
    q_est: ArrayLike, q_ref: ArrayLike, movement: Optional[ArrayLike] = None
) -> BroadErrors: ...
def evaluate(recording: Recording, estimates: Estimates) -> BroadErrors: ...
def table2_bands(
    q_est: ArrayLike,
    q_ref: ArrayLike,
    gyr: ArrayLike,
    rate_hz: float,
    *,
    rest_below_dps: float = 5.0,
    fast_above_dps: float = 60.0,
    smoothing_s: float = 0.25,
    coverage: float = 0.95,
) -> Dict[str, Dict[str, float]]:
    """{'rest'|'slow'|'fast': {'yaw_deg', 'pitch_deg', 'roll_deg', 'samples'}}"""
def euler_zxy(quat: ArrayLike) -> Array: ...
def trial_name(path: str) -> str: ...
def broad_tuning_trials() -> List[str]: ...
def broad_holdout_trials() -> List[str]: ...
def read_trial_groups(trials_json: str) -> Dict[str, List[str]]: ...

# Calibration ----------------------------------------------------------------

class AxisCalibration:
    def __init__(
        self, scale_misalignment: Optional[ArrayLike] = None, bias: Optional[ArrayLike] = None
    ) -> None: ...
    @property
    def scale_misalignment(self) -> Array: ...
    @property
    def bias(self) -> Array: ...
    def is_identity(self) -> bool: ...
    def apply(self, raw: ArrayLike) -> Array:
        """S^-1 (raw - b) for (N, 3) raw readings."""

class NodeCalibration:
    def __init__(
        self,
        gyr: AxisCalibration = ...,
        acc: AxisCalibration = ...,
        mag: AxisCalibration = ...,
        node_id: int = 0,
        sensor_model: str = "",
        date: str = "",
        temperature_c: Optional[float] = None,
    ) -> None: ...
    gyr: AxisCalibration
    acc: AxisCalibration
    mag: AxisCalibration
    node_id: int
    sensor_model: str
    date: str
    @property
    def temperature_c(self) -> Optional[float]: ...
    def apply(
        self, gyr: ArrayLike, acc: ArrayLike, mag: Optional[ArrayLike] = None
    ) -> Tuple[Array, Array, Optional[Array]]: ...

def read_calibration(path: str) -> NodeCalibration: ...
def write_calibration_json(path: str, calibration: NodeCalibration) -> None: ...
def detect_static(
    acc: ArrayLike,
    gyr: Optional[ArrayLike],
    rate_hz: float,
    *,
    initial_rest_s: float = 3.0,
    threshold_factor: float = 4.0,
) -> List[Tuple[int, int]]: ...
def calibrate_accelerometer(
    acc: ArrayLike,
    gyr: ArrayLike,
    rate_hz: float,
    *,
    gravity: float = 9.81,
    initial_rest_s: float = 3.0,
    threshold_factor: float = 4.0,
) -> Dict[str, Any]: ...
def calibrate_gyroscope(
    gyr: ArrayLike,
    acc: ArrayLike,
    rate_hz: float,
    acc_calibration: AxisCalibration,
    *,
    initial_rest_s: float = 3.0,
    threshold_factor: float = 4.0,
) -> Dict[str, Any]: ...
def calibrate_magnetometer(
    mag: ArrayLike,
    acc: ArrayLike,
    gyr: ArrayLike,
    rate_hz: float,
    acc_calibration: AxisCalibration = ...,
    *,
    field_ut: float = 0.0,
    initial_rest_s: float = 3.0,
    threshold_factor: float = 4.0,
) -> Dict[str, Any]: ...
def allan_deviation(
    y: ArrayLike, rate_hz: float, *, points_per_decade: int = 10, max_tau_fraction: float = 0.1
) -> Dict[str, Any]: ...
