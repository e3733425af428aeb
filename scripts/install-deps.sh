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
  libboost-dev clang-14 libclang-rt-14-dev clang-format-14 clang-tidy-14 \
  >/dev/null
# The hub's web page (web/, docs/web.md): node and npm bundle it, Debian's
# chromium runs its end-to-end test. A node that already brings its own npm
# (e.g. a nodesource nodejs, which conflicts with Debian's npm) is kept.
web_pkgs="chromium"
command -v npm >/dev/null 2>&1 || web_pkgs="nodejs npm $web_pkgs"
# shellcheck disable=SC2086
apt-get install -y -qq --no-install-recommends $web_pkgs >/dev/null
echo "mimu: build dependencies installed"
