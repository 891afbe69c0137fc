#!/usr/bin/env bash
# `make demo`: runs the main job on an embedded default.
# The full pipeline (synthetic street -> VO -> fusion -> BA refresh) is not built yet (issues 4-7);
# until it is, this demo honestly runs what exists: the synthetic world generator, dataset
# detection, and the trajectory evaluator on the real data in ../shared/data when present.
set -euo pipefail
build_dir=${1:-build}
bin="$build_dir/bin/dualgrid"
root=$(cd "$(dirname "$0")/.." && pwd)
data=${DG_SHARED_DATA_DIR:-$root/../shared/data}
out=${DG_DEMO_OUT:-$root/out/demo}
mkdir -p "$out"

echo "== dualgrid demo =="
echo "NOTE: fusion, tracking and drift correction (fuse, track, run) are not implemented yet;"
echo "      this demo shows what exists today."
echo
echo "-- 1. a synthetic ICL-NUIM-like room: 60 RGB-D frames with Kinect noise and 1 % outliers"
"$bin" synth --scene room --frames 60 --noise kinect --outliers 0.01 --out "$out/room"
echo
echo "-- 2. the dataset reader detects and validates it"
"$bin" info --data "$out/room"
for name in kitti-06-stereo-51 7scenes-redkitchen-500; do
  if [ -d "$data/$name" ]; then
    echo
    echo "-- real data: dualgrid info --data $data/$name"
    "$bin" info --data "$data/$name"
  fi
done
if [ -f "$data/trajectories/KITTI_00_ORB.txt" ]; then
  echo
  echo "-- 3. trajectory evaluation: ORB-SLAM2 on KITTI 00 against ground truth (KITTI devkit metric)"
  "$bin" eval traj --gt "$data/trajectories/KITTI_00_gt.txt" --est "$data/trajectories/KITTI_00_ORB.txt" \
    --out "$out/eval_kitti00"
fi
echo
echo "-- the main job, 'dualgrid run', is not built yet:"
if "$bin" run 2>&1; then :; else echo "(exit code $?: not implemented yet, as it says)"; fi
echo
echo "Outputs: $out (room/ with rgb, depth, outlier labels, gt_mesh.ply, synth.json; eval_kitti00/ with traj.json and PNG plots)"
