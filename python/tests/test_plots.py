"""The matplotlib figures: written as PNG and SVG, refused otherwise."""

import pytest

import mimu


@pytest.mark.parametrize("ext", ["png", "svg"])
def test_figures_are_written(tmp_path, trial30, ext):
    est = mimu.run_filter(trial30, "ekf2")
    for name, draw in (("orientation", lambda p: mimu.plots.plot_orientation(trial30, est, p)),
                       ("error", lambda p: mimu.plots.plot_error(trial30, est, p)),
                       ("allan", lambda p: mimu.plots.plot_allan(trial30, p))):
        path = tmp_path / f"{name}.{ext}"
        draw(str(path))
        assert path.stat().st_size > 10_000, name


def test_bad_extension_and_missing_reference(tmp_path, trial30):
    est = mimu.run_filter(trial30, "madgwick")
    with pytest.raises(ValueError, match=r"\.png or \.svg"):
        mimu.plots.plot_error(trial30, est, str(tmp_path / "x.pdf"))
    bare = mimu.Recording(trial30.gyr, trial30.acc, sampling_rate_hz=trial30.sampling_rate_hz)
    with pytest.raises(ValueError, match="no reference"):
        mimu.plots.plot_orientation(bare, est)
