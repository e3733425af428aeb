"""The offline chain and the metrics against the C++ CLI of the same build."""

import json
import subprocess

import numpy as np
import pytest

import mimu
from conftest import CLI, TRIAL01, TRIAL30


def cli_eval(trial, filt):
    out = subprocess.run([CLI, "eval", "-q", "--json", "--filter", filt, str(trial)],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)["trials"][0]


@pytest.mark.parametrize("trial,filt", [(TRIAL01, "ekf2"), (TRIAL30, "ekf2"), (TRIAL30, "robust")])
def test_run_filter_matches_mimu_eval(trial, filt):
    rec = mimu.read_recording(str(trial))
    err = mimu.evaluate(rec, mimu.run_filter(rec, filt))
    want = cli_eval(trial, filt)
    assert err.total_rmse_deg == pytest.approx(want["total_rmse_deg"], abs=1e-9)
    assert err.heading_rmse_deg == pytest.approx(want["heading_rmse_deg"], abs=1e-9)
    assert err.inclination_rmse_deg == pytest.approx(want["inclination_rmse_deg"], abs=1e-9)
    assert err.samples == want["samples"]


def test_bare_filter_is_run_filter_without_the_chain(trial30):
    rec = trial30
    est = mimu.run_filter(rec, "ekf2", static_gyro_bias=False, repeated_mag_as_missing=False)
    bare = mimu.Filter("ekf2", static_gyro_bias=False, repeated_mag_as_missing=False)
    quat, flags = bare.update_batch(rec.time_ns, rec.gyr, rec.acc, rec.mag)
    assert np.array_equal(est.quat, quat)
    assert np.array_equal(est.flags, flags)


@pytest.mark.parametrize("name", ["ekf2", "robust"])
def test_streaming_filter_gives_what_run_filter_gives(trial30, name):
    # The per-node chain (static gyro bias, held magnetometer rows) runs in
    # front of a streaming Filter by default, as in run_filter and the hub.
    rec = trial30
    est = mimu.run_filter(rec, name)
    quat, _ = mimu.Filter(name).update_batch(rec.time_ns, rec.gyr, rec.acc, rec.mag)
    assert np.array_equal(est.quat, quat)
    if mimu.uses_static_gyro_bias_by_default(name):
        off, _ = mimu.Filter(name, static_gyro_bias=False).update_batch(
            rec.time_ns, rec.gyr, rec.acc, rec.mag)
        assert mimu.broad_errors(quat, rec.ref_quat, rec.movement).total_rmse_deg < \
            mimu.broad_errors(off, rec.ref_quat, rec.movement).total_rmse_deg


def test_error_angles_give_the_rmse(trial01):
    est = mimu.run_filter(trial01, "ekf2")
    ang = mimu.error_angles(est.quat, trial01.ref_quat)
    keep = (trial01.movement != 0) & np.isfinite(ang[:, 0])
    rms = np.sqrt(np.mean(ang[keep] ** 2, axis=0))
    err = mimu.broad_errors(est.quat, trial01.ref_quat, trial01.movement)
    assert rms == pytest.approx([err.total_rmse_deg, err.heading_rmse_deg,
                                 err.inclination_rmse_deg], rel=1e-12)


def test_table2_matches_mimu_eval(trial01):
    est = mimu.run_filter(trial01, "ekf2")
    t2 = mimu.table2_bands(est.quat, trial01.ref_quat, trial01.gyr, trial01.sampling_rate_hz)
    out = subprocess.run([CLI, "eval", "-q", "--table2", "--filter", "ekf2", str(TRIAL01)],
                         check=True, capture_output=True, text=True).stdout
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines()[-4:]}
    for k, name in enumerate(("rest", "slow", "fast")):
        for angle in ("yaw", "pitch", "roll"):
            assert t2[name][angle + "_deg"] == pytest.approx(float(rows[angle][k]), abs=0.005)
        assert t2[name]["samples"] == int(rows["samples"][k])


def test_bad_options_raise():
    rec = mimu.Recording(np.zeros((10, 3)), np.tile([0, 0, 9.81], (10, 1)), sampling_rate_hz=100)
    with pytest.raises(mimu.ParamError, match="q_variancee"):
        mimu.run_filter(rec, "ekf1", {"q_variancee": 1})
    with pytest.raises(ValueError, match="frame"):
        mimu.run_filter(rec, "ekf1", frame="xyz")
    with pytest.raises(ValueError, match="no reference"):
        mimu.evaluate(rec, mimu.run_filter(rec))
