#!/usr/bin/env bash
# Installs the Debian 12 packages mimu builds and tests with (run as root).
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends \
  ca-certificates cmake ninja-build g++ pkg-config \
  libeigen3-dev libhdf5-dev libcli11-dev nlohmann-json3-dev libfmt-dev \
  libgtest-dev libgmock-dev libbenchmark-dev \
  gcc-arm-none-eabi libnewlib-arm-none-eabi libstdc++-arm-none-eabi-newlib qemu-system-arm \
  gnuplot-nox \
  libmosquitto-dev mosquitto \
  python3 python3-dev python3-numpy python3-pytest python3-matplotlib pybind11-dev \
  libboost-dev clang-14 libclang-rt-14-dev \
  >/dev/null
echo "mimu: build dependencies installed"
