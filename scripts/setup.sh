#!/usr/bin/env bash
# Install what is missing from Debian 12, configure and build fiore (Release, into build/).
# Idempotent: when every package is present and the build is current it takes seconds.
#   scripts/setup.sh            install + configure + build
#   scripts/setup.sh --no-build install only
set -euo pipefail
cd "$(dirname "$0")/.."

# Exactly the Debian packages the project builds and tests with.
PACKAGES=(
  build-essential cmake pkg-config ccache clang-format python3 clang libclang-rt-14-dev
  libeigen3-dev liburdfdom-dev libtinyxml2-dev
  nlohmann-json3-dev libspdlog-dev libcli11-dev libasio-dev
  libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libbullet-dev libosmesa6-dev
  libfcl-dev libccd-dev libompl-dev libyaml-cpp-dev
  libboost-serialization-dev libboost-filesystem-dev libboost-system-dev
  libsqlite3-dev
  # ROS 1 (hardware/ros backend and its twin-backed emulator; docs/HARDWARE.md)
  libroscpp-dev libactionlib-dev python3-rosmaster python3-genmsg python3-gencpp
  ros-std-msgs libstd-msgs-dev ros-geometry-msgs libgeometry-msgs-dev ros-sensor-msgs
  libsensor-msgs-dev libnav-msgs-dev ros-trajectory-msgs libtrajectory-msgs-dev
  ros-actionlib-msgs libactionlib-msgs-dev libtf2-msgs-dev
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup: all ${#PACKAGES[@]} Debian packages present"
fi

if [ "${1:-}" = "--no-build" ]; then exit 0; fi

cmake --preset release >/dev/null
cmake --build --preset release -j "$(nproc)"
echo "setup: build ready in build/"
