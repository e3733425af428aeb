"""mimu: wearable magnetic-inertial (MIMU) orientation tracking from Python.

The compiled core (mimu._mimu, pybind11) holds the C++ library's filters,
calibration, readers/writers and metrics; numpy arrays go in and come out
(N x 3 float64 for gyr/acc/mag, N x 4 [w, x, y, z] for quaternions, sensor
frame relative to ENU). mimu.plots draws the figures with matplotlib.

    import mimu
    rec = mimu.read_recording("trial.hdf5")
    est = mimu.run_filter(rec, "ekf2")        # as `mimu eval` runs it
    print(mimu.evaluate(rec, est))            # BROAD's RMSE figures

    f = mimu.Filter("robust", {"tau_mag": 20.0})
    quat, flags = f.update_batch(rec.time_s, rec.gyr, rec.acc, rec.mag)

C++ errors arrive with the same message: ParamError (a ValueError) for bad
filter names and parameters, IoError (an OSError) for files, ValueError for
bad arrays. See docs/python.md.
"""

from ._mimu import (  # noqa: F401  (the public API, re-exported)
    FLAGS,
    AxisCalibration,
    BroadErrors,
    Estimates,
    Filter,
    IoError,
    NodeCalibration,
    ParamError,
    Recording,
    __version__,
    allan_deviation,
    broad_errors,
    broad_holdout_trials,
    broad_tuning_trials,
    calibrate_accelerometer,
    calibrate_gyroscope,
    calibrate_magnetometer,
    default_params,
    describe_params,
    detect_static,
    error_angles,
    euler_zxy,
    evaluate,
    filter_names,
    read_broad_hdf5,
    read_calibration,
    read_csv,
    read_opensense_sto,
    read_recording,
    read_trial_groups,
    run_filter,
    table2_bands,
    trial_name,
    uses_static_gyro_bias_by_default,
    write_calibration_json,
    write_estimates,
    write_opensense_sto,
    write_recording,
)


def flag_names(flags: int) -> list:
    """Names of the FLAGS bits set in one per-sample flags value."""
    return [name for name, bit in FLAGS.items() if int(flags) & bit]


from . import plots  # noqa: E402,F401  (matplotlib is imported only when a figure is drawn)
