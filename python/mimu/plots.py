"""Figures with matplotlib (Debian's python3-matplotlib), as `mimu plot` draws
them with gnuplot: orientation against the reference with the error in an
inset (the paper's Figs. 10-12), the error over time, the Allan deviation.

Each function takes numpy data or mimu objects, draws one figure, writes it
to `path` (.png or .svg, by extension) when given and returns the
matplotlib Figure.
"""

from __future__ import annotations

import numpy as np

from . import _mimu

_ANGLES = ("yaw", "pitch", "roll")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only: no display needed
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path):
    if path is not None:
        if not str(path).lower().endswith((".png", ".svg")):
            raise ValueError(f"{path}: a figure is written as .png or .svg")
        fig.savefig(path, dpi=110)
    return fig


def _wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def _gaps(a):
    """A copy of angles `a` with NaN where consecutive values jump by more
    than 180 deg (a wrap at +-180), so lines break instead of crossing the
    panel."""
    a = np.array(a, dtype=float)
    jump = np.abs(np.diff(a)) > 180.0
    a[1:][jump] = np.nan
    return a


def _robust_limit(err):
    """Symmetric limit holding 99.5 % of |err|: samples near gimbal lock,
    where yaw and roll are ill-defined, would otherwise set the scale."""
    finite = np.abs(err[np.isfinite(err)])
    if finite.size == 0:
        return 1.0
    return max(1.0, float(np.ceil(np.quantile(finite, 0.995) * 1.2)))


def plot_orientation(recording, estimates, path=None, title=None):
    """ZXY Euler angles of `estimates` against the recording's optical
    reference, one panel per angle, with the error (estimate - reference,
    wrapped to +-180 deg) in an inset of each panel."""
    ref = recording.ref_quat
    if ref is None:
        raise ValueError(f"{recording.source}: no reference orientation to plot against")
    plt = _pyplot()
    t = estimates.time_s - estimates.time_s[0]
    est_e = _mimu.euler_zxy(estimates.quat)
    ref_e = _mimu.euler_zxy(ref)
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for k, ax in enumerate(axes):
        wraps = k != 1  # pitch stays within +-90 deg
        ref_k = _gaps(ref_e[:, k]) if wraps else ref_e[:, k]
        est_k = _gaps(est_e[:, k]) if wraps else est_e[:, k]
        ax.plot(t, ref_k, color="0.2", lw=1.2, label="reference (optical)")
        ax.plot(t, est_k, color="#d62728", lw=1.0, ls="--", label=estimates.filter)
        ax.set_ylabel(f"{_ANGLES[k]} (deg)")
        ax.set_xlim(t[0], t[-1])
        ax.grid(alpha=0.3)
        inset = ax.inset_axes([0.66, 0.56, 0.32, 0.40])
        err = _wrap_deg(est_e[:, k] - ref_e[:, k])
        inset.plot(t, err, color="#1f77b4", lw=0.8)
        lim = _robust_limit(err)
        inset.set_ylim(-lim, lim)
        inset.set_xlim(t[0], t[-1])
        inset.set_title("error (deg)", fontsize=8, pad=2)
        inset.tick_params(labelsize=7)
        inset.grid(alpha=0.3)
    axes[0].legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title or f"{_mimu.trial_name(recording.source)}: {estimates.filter} vs reference")
    fig.tight_layout()
    return _save(fig, path)


def plot_error(recording, estimates, path=None, title=None):
    """BROAD's error angles (total, heading, inclination) over time; the
    samples outside the movement phases are shaded."""
    if recording.ref_quat is None:
        raise ValueError(f"{recording.source}: no reference orientation to plot against")
    plt = _pyplot()
    t = estimates.time_s - estimates.time_s[0]
    err = _mimu.error_angles(estimates.quat, recording.ref_quat)
    fig, ax = plt.subplots(figsize=(10, 4))
    for k, (name, color) in enumerate(
        (("total", "0.2"), ("heading", "#d62728"), ("inclination", "#1f77b4"))
    ):
        ax.plot(t, err[:, k], lw=1.0, color=color, label=name)
    mv = recording.movement
    if mv is not None:
        ax.fill_between(t, 0, 1, where=mv == 0, transform=ax.get_xaxis_transform(),
                        color="0.85", alpha=0.6, lw=0, label="not counted (rest)")
    ax.set_xlabel("time (s)")
    ax.set_xlim(t[0], t[-1])
    ax.set_ylabel("error (deg)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title or f"{_mimu.trial_name(recording.source)}: {estimates.filter} error")
    fig.tight_layout()
    return _save(fig, path)


def plot_allan(recording, path=None, title=None):
    """Allan deviation of every gyro (deg/s) and accelerometer (m/s^2) axis
    of a static recording (the paper's Fig. 3)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, data, scale, unit, name in (
        (axes[0], recording.gyr, 180.0 / np.pi, "deg/s", "gyroscope"),
        (axes[1], recording.acc, 1.0, "m/s^2", "accelerometer"),
    ):
        for k, axis in enumerate("xyz"):
            c = _mimu.allan_deviation(data[:, k] * scale, recording.sampling_rate_hz)
            ax.loglog(c["tau_s"], c["adev"], lw=1.3, label=axis)
        ax.set_xlabel("tau (s)")
        ax.set_ylabel(f"Allan deviation ({unit})")
        ax.set_title(name)
        ax.grid(which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title or f"{_mimu.trial_name(recording.source)}: Allan deviation")
    fig.tight_layout()
    return _save(fig, path)
