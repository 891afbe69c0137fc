#!/usr/bin/env bash
# `make demo`: runs the main job on an embedded default.
# The full pipeline (synthetic street -> VO -> fusion -> BA refresh, `dualgrid run`) is not built
# yet (issues 6-7); until it is, this demo honestly runs what exists: the synthetic world
# generator, fusion with supplied poses (weighted and RFusion) evaluated against the ground-truth
# mesh, dataset detection, the stereo visual odometry on real KITTI, and the trajectory evaluator
# on the real data in ../shared/data when present.
set -euo pipefail
build_dir=${1:-build}
bin="$build_dir/bin/dualgrid"
root=$(cd "$(dirname "$0")/.." && pwd)
data=${DG_SHARED_DATA_DIR:-$root/../shared/data}
out=${DG_DEMO_OUT:-$root/out/demo}
mkdir -p "$out"

echo "== dualgrid demo =="
echo "NOTE: drift correction and the whole system ('dualgrid run') are not implemented yet; this"
echo "      demo shows what exists today: synthetic data, fusion with supplied poses, the visual"
echo "      odometry front end on KITTI, evaluation."
echo
echo "-- 1. a synthetic ICL-NUIM-like room: 60 RGB-D frames with Kinect noise and 1 % outliers"
"$bin" synth --scene room --frames 60 --noise kinect --outliers 0.01 --out "$out/room"
echo
echo "-- 2. the dataset reader detects and validates it"
"$bin" info --data "$out/room"
for integrator in weighted rfusion; do
  echo
  echo "-- 3. fuse the noisy room with its ground-truth poses ($integrator, SORF, 2 cm voxels); evaluate"
  "$bin" fuse --data "$out/room" --integrator "$integrator" --voxel-size 0.02 --set filter=sorf \
    --out "$out/fused_$integrator" 2>/dev/null
  "$bin" eval surface --gt "$out/room/gt_mesh.ply" --mesh "$out/fused_$integrator/mesh.ply" \
    --samples 200000 --out "$out/eval_$integrator"
done
for name in kitti-06-stereo-51 7scenes-redkitchen-500; do
  if [ -d "$data/$name" ]; then
    echo
    echo "-- real data: dualgrid info --data $data/$name"
    "$bin" info --data "$data/$name"
  fi
done
if [ -d "$data/kitti-06-stereo-51" ]; then
  echo
  echo "-- 4. stereo visual odometry on real KITTI 06 (51 frames), evaluated against its poses"
  "$bin" track --data "$data/kitti-06-stereo-51" --out "$out/track_kitti06" 2>/dev/null
  "$bin" eval traj --gt "$data/kitti-06-stereo-51/poses.txt" \
    --est "$out/track_kitti06/trajectory.kitti.txt" --out "$out/eval_track_kitti06"
fi
if [ -f "$data/trajectories/KITTI_00_ORB.txt" ]; then
  echo
  echo "-- 5. trajectory evaluation: ORB-SLAM2 on KITTI 00 against ground truth (KITTI devkit metric)"
  "$bin" eval traj --gt "$data/trajectories/KITTI_00_gt.txt" --est "$data/trajectories/KITTI_00_ORB.txt" \
    --out "$out/eval_kitti00"
fi
echo
echo "-- the main job, 'dualgrid run', is not built yet:"
if "$bin" run 2>&1; then :; else echo "(exit code $?: not implemented yet, as it says)"; fi
echo
echo "Outputs in $out: room/ (rgb, depth, outlier labels, gt_mesh.ply, synth.json),"
echo "  fused_*/ (mesh.ply, map.vdb, report.json), eval_*/ (surface.json, heatmap.ply, plots),"
echo "  track_kitti06/ (trajectory.kitti.txt, trajectory.tum.txt, report.json), eval_track_kitti06/,"
echo "  eval_kitti00/ (traj.json, traj_top.png, traj_error.png)"
