"""Shared fixtures: the real BROAD trials and the CLI of the same build, from
the environment CTest sets (python/CMakeLists.txt)."""

import os
import pathlib

import pytest

import mimu

BROAD = pathlib.Path(os.environ.get("MIMU_BROAD_DIR", "../shared/data/broad"))
CLI = os.environ.get("MIMU_CLI_PATH", "mimu")
SOURCE = pathlib.Path(os.environ.get("MIMU_SOURCE_DIR", pathlib.Path(__file__).parents[2]))
TRIAL01 = BROAD / "01_undisturbed_slow_rotation_A.hdf5"
TRIAL30 = BROAD / "30_disturbed_stationary_magnet_C.hdf5"


@pytest.fixture(scope="session")
def trial01():
    return mimu.read_recording(str(TRIAL01))


@pytest.fixture(scope="session")
def trial30():
    return mimu.read_recording(str(TRIAL30))
