"""Readers and writers: BROAD HDF5, estimates, OpenSense .sto."""

import math

import numpy as np
import pytest

import mimu
from conftest import SOURCE, TRIAL01


def test_read_a_broad_trial(trial01):
    r = trial01
    n = len(r)
    assert r.gyr.shape == r.acc.shape == r.mag.shape == (n, 3)
    assert r.ref_quat.shape == (n, 4)
    assert r.movement.shape == (n,) and set(np.unique(r.movement)) <= {0, 1}
    assert r.time_ns.dtype == np.int64 and np.all(np.diff(r.time_ns) > 0)
    assert r.sampling_rate_hz == pytest.approx(286.0, abs=1)
    assert r.source == str(TRIAL01)


def test_recording_arrays_are_views_not_copies(trial01):
    # Indexing rec.gyr[i] in a loop must not copy the whole array each time.
    r = trial01
    assert np.shares_memory(r.gyr, r.gyr) and np.shares_memory(r.time_ns, r.time_ns)
    assert not r.gyr.flags.writeable
    with pytest.raises(ValueError):
        r.gyr[0, 0] = 1.0
    copy = np.array(r.gyr)
    copy[0, 0] += 1.0
    assert r.gyr[0, 0] != copy[0, 0]


def test_io_errors_carry_the_message(tmp_path):
    with pytest.raises(mimu.IoError, match="nothing.hdf5"):
        mimu.read_recording(str(tmp_path / "nothing.hdf5"))
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z\n0,1,2,abc,0,0,9.8\n")
    with pytest.raises(OSError, match=r"bad.csv:2: column 'gyr_z': 'abc' is not a number"):
        mimu.read_csv(str(bad))


def test_recording_round_trip(tmp_path, trial01):
    n = 1000
    r = mimu.Recording(trial01.gyr[:n], trial01.acc[:n], trial01.mag[:n], trial01.time_ns[:n],
                       ref_quat=trial01.ref_quat[:n], movement=trial01.movement[:n], info="cut")
    path = tmp_path / "cut.hdf5"
    mimu.write_recording(str(path), r)
    back = mimu.read_recording(str(path))
    for name in ("gyr", "acc", "time_ns", "movement"):
        assert np.array_equal(getattr(back, name), getattr(r, name)), name
    assert np.array_equal(np.isnan(back.mag), np.isnan(r.mag))
    assert back.info == "cut"


def test_estimates_csv(tmp_path, trial01):
    est = mimu.run_filter(trial01, "madgwick")
    path = tmp_path / "est.csv"
    mimu.write_estimates(str(path), est)
    lines = path.read_text().splitlines()
    assert lines[0] == "time_s,qw,qx,qy,qz,yaw_deg,pitch_deg,roll_deg,flags"
    assert len(lines) == len(est) + 1
    assert est.euler_zxy.shape == (len(est), 3)


def test_opensense_sto_matches_the_hand_checked_file(tmp_path):
    # The C library's functions, as the C++ test uses (numpy's may differ in the last bit).
    h, c, s = math.sqrt(0.5), math.cos(math.pi / 8), math.sin(math.pi / 8)
    quats = {"pelvis": np.array([[1, 0, 0, 0], [c, s, 0, 0], [h, 0, -h, 0]]),
             "femur_r": np.array([[h, 0, 0, h], [0.5, -0.5, 0.5, -0.5], [0, 0, 0, 1]])}
    path = tmp_path / "two.sto"
    mimu.write_opensense_sto(path, np.array([0, 1, 2]) / 100.0, quats, 100.0)
    want = (SOURCE / "tests/data/opensense_two_imus.sto").read_bytes()
    assert path.read_bytes() == want
    back = mimu.read_opensense_sto(path)
    assert back["rate_hz"] == 100.0 and list(back["quats"]) == ["pelvis", "femur_r"]
    assert np.array_equal(back["quats"]["femur_r"], quats["femur_r"])


def test_opensense_read_error_names_the_line(tmp_path):
    p = tmp_path / "bad.sto"
    p.write_text("DataRate=100\nDataType=Quaternion\nendheader\ntime\tpelvis_imu\n0\t1,0,0\n")
    with pytest.raises(mimu.IoError, match=r"bad.sto:5: column 'pelvis_imu': expected w,x,y,z"):
        mimu.read_opensense_sto(p)
