#!/usr/bin/env bash
# Installs the Debian 12 packages dualgrid needs to build, test and run.
# Non-interactive and idempotent: packages already present are skipped.
#   scripts/install-deps.sh           core build + test dependencies
#   scripts/install-deps.sh --bench   also the optional peers for benchmarks (Open3D, PCL, CloudCompare)
#   scripts/install-deps.sh --fuzz    also clang + libFuzzer runtime for the fuzz targets
#   scripts/install-deps.sh --check   only report what is missing (exit 1 if anything is)
set -euo pipefail

CORE=(
  build-essential cmake pkg-config ccache git
  libeigen3-dev
  libceres-dev libsuitesparse-dev libgoogle-glog-dev libgflags-dev
  libopencv-dev
  libopengv-dev
  libopenvdb-dev libboost-iostreams-dev libtbb-dev libblosc-dev
  libyaml-cpp-dev libcli11-dev libspdlog-dev libfmt-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libcgal-dev libgmp-dev libmpfr-dev
  python3-matplotlib python3-numpy
  clang-format
)
BENCH=(libopen3d-dev libpcl-dev cloudcompare xvfb)
FUZZ=(clang-14 libclang-rt-14-dev)

want=("${CORE[@]}")
check_only=0
for arg in "$@"; do
  case "$arg" in
    --bench) want+=("${BENCH[@]}") ;;
    --fuzz) want+=("${FUZZ[@]}") ;;
    --check) check_only=1 ;;
    -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
    *) echo "install-deps.sh: unknown argument '$arg' (see --help)" >&2; exit 2 ;;
  esac
done

missing=()
for pkg in "${want[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q 'install ok installed'; then
    missing+=("$pkg")
  fi
done

if [ "${#missing[@]}" -eq 0 ]; then
  echo "install-deps: all ${#want[@]} packages present"
  exit 0
fi
if [ "$check_only" -eq 1 ]; then
  echo "install-deps: missing: ${missing[*]}"
  exit 1
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "install-deps: not root and no sudo; install: ${missing[*]}" >&2; exit 1; }
  SUDO="sudo"
fi

echo "install-deps: installing ${#missing[@]} package(s): ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq || { echo "install-deps: apt-get update failed" >&2; exit 1; }
if ! $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/tmp/dg-install-deps.log 2>&1; then
  # Retry one by one so the failing package is named.
  for pkg in "${missing[@]}"; do
    if ! $SUDO apt-get install -y -qq --no-install-recommends "$pkg" >>/tmp/dg-install-deps.log 2>&1; then
      echo "install-deps: FAILED to install package '$pkg' (log: /tmp/dg-install-deps.log)" >&2
      exit 1
    fi
  done
fi
echo "install-deps: done"
