"""The filters from Python: strict parameters, batch == per-sample, states."""

import numpy as np
import pytest

import mimu


def test_every_registry_filter_is_there():
    assert mimu.filter_names() == ["robust", "ekf2", "ekf1", "madgwick", "mahony"]
    for name in mimu.filter_names():
        assert mimu.Filter(name).name == name
        assert set(mimu.Filter(name).params) == set(mimu.default_params(name))


def test_unknown_parameter_names_the_key():
    with pytest.raises(mimu.ParamError, match="tau_magg"):
        mimu.Filter("robust", {"tau_magg": 3.0})
    with pytest.raises(mimu.ParamError, match="nofilter"):
        mimu.Filter("nofilter")
    with pytest.raises(ValueError):  # ParamError is a ValueError
        mimu.default_params("nofilter")


def test_given_parameters_are_in_force():
    f = mimu.Filter("madgwick", {"beta": 0.05})
    assert f.params["beta"] == 0.05
    assert f.params["broad_start"] == mimu.default_params("madgwick")["broad_start"]


@pytest.mark.parametrize("name", ["robust", "ekf2", "ekf1", "madgwick", "mahony"])
def test_batch_equals_per_sample(trial01, name):
    n = 3000
    t, gyr, acc, mag = trial01.time_s[:n], trial01.gyr[:n], trial01.acc[:n], trial01.mag[:n]
    quat, flags = mimu.Filter(name).update_batch(t, gyr, acc, mag)
    assert quat.shape == (n, 4) and flags.shape == (n,) and flags.dtype == np.uint32
    one = mimu.Filter(name)
    for i in range(n):
        q = one.update(gyr[i], acc[i], mag[i], t=t[i])
        assert np.array_equal(q, quat[i]), i
        assert one.flags == flags[i], i
    # Two batches in a row continue the state: the same as one batch.
    two = mimu.Filter(name)
    q1, _ = two.update_batch(t[:1000], gyr[:1000], acc[:1000], mag[:1000])
    q2, _ = two.update_batch(t[1000:], gyr[1000:], acc[1000:], mag[1000:])
    assert np.array_equal(np.vstack([q1, q2]), quat)


def test_nanosecond_and_second_times_agree(trial01):
    n = 500
    a, _ = mimu.Filter("ekf2").update_batch(trial01.time_s[:n], trial01.gyr[:n], trial01.acc[:n])
    b, _ = mimu.Filter("ekf2").update_batch(trial01.time_ns[:n], trial01.gyr[:n], trial01.acc[:n])
    assert np.array_equal(a, b)


def test_bad_arrays_are_clear_errors(trial01):
    f = mimu.Filter()
    with pytest.raises(ValueError, match=r"gyr: expected an array of shape \(N, 3\), got \(10, 4\)"):
        f.update_batch(np.zeros(10), np.zeros((10, 4)), np.zeros((10, 3)))
    with pytest.raises(ValueError, match="acc: expected 10 rows"):
        f.update_batch(np.zeros(10), np.zeros((10, 3)), np.zeros((9, 3)))
    with pytest.raises(ValueError, match="exactly one of t"):
        f.update([0, 0, 0], [0, 0, 9.81])


def test_robust_state_learns_the_field(trial01):
    f = mimu.Filter("robust")
    n = int(30 * trial01.sampling_rate_hz)  # the initial rest
    f.update_batch(trial01.time_s[:n], trial01.gyr[:n], trial01.acc[:n], trial01.mag[:n])
    s = f.state
    assert s["mag_ref_valid"] and s["rest"]
    assert 30 < s["mag_ref_norm"] < 70  # uT: the earth field where BROAD was recorded
    assert s["bias"].shape == (3,)
    assert np.isclose(np.linalg.norm(s["quaternion"]), 1.0)


def test_ekf_state_has_the_adaptive_terms(trial01):
    f = mimu.Filter("ekf2")
    f.update_batch(trial01.time_s[:200], trial01.gyr[:200], trial01.acc[:200], trial01.mag[:200])
    s = f.state
    assert s["covariance"].shape == (4, 4)
    assert np.allclose(s["covariance"], s["covariance"].T)
    assert s["mag_model"] in ("none", "reference", "residual", "inclination")
    assert s["q_variance"] > 0


def test_flag_names():
    assert mimu.flag_names(mimu.FLAGS["acc_used"] | mimu.FLAGS["rest"]) == ["acc_used", "rest"]


def test_parameter_tables_describe_every_default():
    # The table that reads parameter files is the one described: every
    # default it reports is what the filter is built with.
    for name in mimu.filter_names():
        rows = mimu.describe_params(name)
        defaults = mimu.default_params(name)
        for row in rows:
            node = defaults
            for part in row["name"].split("."):
                node = node[part]
            assert node == row["default"], row["name"]
            assert row["doc"], row["name"]
        top = {r["name"].split(".")[0] for r in rows}
        assert top == set(defaults)
    with pytest.raises(mimu.ParamError, match="gyro_bias"):
        mimu.describe_params("nosuchtable")


def test_a_bound_in_the_table_is_enforced():
    with pytest.raises(mimu.ParamError, match=r"robust\.tau_mag: must be >= 0"):
        mimu.Filter("robust", {"tau_mag": -1.0})
    with pytest.raises(mimu.ParamError, match=r"ekf2\.q\.variance: must be > 0"):
        mimu.Filter("ekf2", {"q": {"variance": 0.0}})
