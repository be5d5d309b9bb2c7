#!/usr/bin/env bash
# Installs everything gpmpc needs to build and test on Debian 12, using apt-get.
# Idempotent: when every package is already present it changes nothing and
# does not touch the network. Run as root (or with sudo available).
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config
  libeigen3-dev
  libsundials-dev
  libnlopt-cxx-dev
  libgtest-dev libgmock-dev
  libxml2-dev libxml2-utils
  libbenchmark-dev
  libcli11-dev
  libzip-dev zlib1g-dev
  gnuplot-nox
  libopenmpi-dev openmpi-bin
  clang libclang-rt-14-dev
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "bootstrap: all ${#packages[@]} packages already installed"
  exit 0
fi

sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi

echo "bootstrap: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
