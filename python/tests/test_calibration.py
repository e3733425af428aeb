"""Calibration from Python: estimation equals `mimu calibrate` on the same
simulated session, and a record goes to JSON and back, and through apply."""

import json
import subprocess

import numpy as np
import pytest

import mimu
from conftest import CLI

SESSION = {
    "scenario": "handheld", "duration_s": 70, "rate_hz": 250, "mag_rate_hz": 125, "seed": 4,
    "environment": {"field_variation_ut": 0, "building_sources": 0},
    "motion": {"rest_positions": 20, "rest_s": [2, 2.5], "gesture_s": [1, 1.5],
               "max_rate_dps": 200, "max_tilt_deg": 180, "workspace_m": 0, "hand_tremor_deg": 0},
}


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    d = tmp_path_factory.mktemp("calib")
    (d / "cal.json").write_text(json.dumps(SESSION))
    subprocess.run([CLI, "simulate", "-q", str(d / "cal.json"), "-o", str(d / "cal.hdf5")],
                   check=True)
    for sensor, merge in (("accel", None), ("gyro", "acc.json"), ("mag", "gyr.json")):
        out = {"accel": "acc.json", "gyro": "gyr.json", "mag": "all.json"}[sensor]
        cmd = [CLI, "calibrate", sensor, str(d / "cal.hdf5"), "-o", str(d / out), "-q"]
        subprocess.run(cmd + (["--merge", str(d / merge)] if merge else []), check=True)
    return d, mimu.read_recording(str(d / "cal.hdf5")), mimu.read_calibration(str(d / "all.json"))


def same(a, b, tol=1e-9):
    assert np.allclose(a.scale_misalignment, b.scale_misalignment, rtol=0, atol=tol)
    assert np.allclose(a.bias, b.bias, rtol=0, atol=tol)


def test_estimation_matches_mimu_calibrate(session):
    _, rec, cli = session
    a = mimu.calibrate_accelerometer(rec.acc, rec.gyr, rec.sampling_rate_hz)
    assert a["rms_after"] < a["rms_before"] / 10
    same(a["calibration"], cli.acc)
    g = mimu.calibrate_gyroscope(rec.gyr, rec.acc, rec.sampling_rate_hz, a["calibration"])
    same(g["calibration"], cli.gyr)
    m = mimu.calibrate_magnetometer(rec.mag, rec.acc, rec.gyr, rec.sampling_rate_hz,
                                    a["calibration"])
    same(m["calibration"], cli.mag)
    assert m["norm_std_after_ut"] < m["norm_std_before_ut"]


def test_record_round_trip_and_apply(session, tmp_path):
    _, rec, cal = session
    path = tmp_path / "again.json"
    cal2 = mimu.NodeCalibration(cal.gyr, cal.acc, cal.mag, node_id=7, sensor_model="sim",
                                temperature_c=21.5)
    mimu.write_calibration_json(str(path), cal2)
    back = mimu.read_calibration(str(path))
    assert back.node_id == 7 and back.sensor_model == "sim" and back.temperature_c == 21.5
    for s in ("gyr", "acc", "mag"):
        same(getattr(back, s), getattr(cal2, s), tol=0)
    gyr, acc, mag = back.apply(rec.gyr, rec.acc, rec.mag)
    # Eq. 4-6 by hand: S^-1 (raw - b).
    s, b = back.acc.scale_misalignment, back.acc.bias
    assert np.allclose(acc, np.linalg.solve(s, (rec.acc - b).T).T, rtol=0, atol=1e-12)
    assert np.array_equal(np.isnan(mag), np.isnan(rec.mag))
    # Calibrated at rest, the specific force has the simulated gravity's norm.
    rest = slice(0, int(2 * rec.sampling_rate_hz))
    assert np.linalg.norm(acc[rest].mean(axis=0)) == pytest.approx(9.81, abs=0.02)
    # run_filter with the record equals the filter on pre-calibrated arrays.
    est = mimu.run_filter(rec, "robust", calibration=back)
    pre = mimu.Recording(gyr, acc, mag, rec.time_ns)
    assert np.array_equal(est.quat, mimu.run_filter(pre, "robust").quat)


def test_singular_scale_is_refused():
    with pytest.raises(ValueError):
        mimu.AxisCalibration(np.zeros((3, 3)), np.zeros(3))


def test_allan_of_white_noise():
    rng = np.random.default_rng(1)
    y = rng.normal(0.0, 0.01, 200_000)  # white noise, sigma 0.01 at 100 Hz
    c = mimu.allan_deviation(y, 100.0)
    # White noise: ADEV(tau) = sigma / sqrt(rate * tau); N = sigma / sqrt(rate).
    assert c["noise_density"] == pytest.approx(0.001, rel=0.05)
    assert c["adev"][0] == pytest.approx(0.01, rel=0.05)
