#!/usr/bin/env bash
# `make demo`: runs the main job on an embedded default.
# The full pipeline (synthetic street -> VO -> fusion -> BA refresh) is not built yet (issues 3-7);
# until it is, this demo honestly runs what exists: dataset detection and validation with
# `dualgrid info` on the real datasets in ../shared/data when they are present.
set -euo pipefail
build_dir=${1:-build}
bin="$build_dir/bin/dualgrid"
data=${DG_SHARED_DATA_DIR:-$(cd "$(dirname "$0")/.." && pwd)/../shared/data}

echo "== dualgrid demo =="
echo "NOTE: the mapping pipeline (synth, fuse, track, run) is not implemented yet; this demo shows"
echo "      what exists today: reading and validating datasets with 'dualgrid info'."
found=0
for name in kitti-06-stereo-51 7scenes-redkitchen-500; do
  if [ -d "$data/$name" ]; then
    found=1
    echo
    echo "-- dualgrid info --data $data/$name"
    "$bin" info --data "$data/$name"
  fi
done
if [ "$found" -eq 0 ]; then
  echo "No real datasets found under $data (set DG_SHARED_DATA_DIR); nothing to show yet."
fi
echo
echo "-- dualgrid run (the main job) --"
if "$bin" run 2>&1; then :; else echo "(exit code $? as expected: not implemented yet)"; fi
