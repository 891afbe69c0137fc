#!/usr/bin/env bash
# `make demo`: the main job on an embedded default. A synthetic KITTI-like stereo street (half
# resolution, noisy images so that the odometry drifts) goes through the whole system,
# `dualgrid run`: stereo VO -> dense SGBM depth -> RFusion into the primary grid, bundle
# adjustment and loop closure in the background, refresh (re-fusion of the keyframes with the
# corrected poses, swapped in). The same frames are run once more without BA and refresh, and
# the surface and trajectory errors of both are printed side by side. With ../shared/data
# present, the real KITTI 06 stereo sequence follows.
set -euo pipefail
build_dir=${1:-build}
bin="$build_dir/bin/dualgrid"
root=$(cd "$(dirname "$0")/.." && pwd)
data=${DG_SHARED_DATA_DIR:-$root/../shared/data}
out=${DG_DEMO_OUT:-$root/out/demo}
frames=${DG_DEMO_FRAMES:-200}
mkdir -p "$out"
start=$(date +%s)

echo "== dualgrid demo =="
echo "-- 1. a synthetic stereo street: $frames frames at half KITTI resolution, image noise 4 grey levels"
"$bin" synth --scene street --trajectory walk --frames "$frames" --resolution-scale 0.5 \
  --image-noise 4 --format kitti --out "$out/street"
echo
echo "-- 2. dualgrid run: stereo VO + RFusion + BA + loop closure + refresh (configs/synthetic_street.yaml)"
"$bin" run --config "$root/configs/synthetic_street.yaml" --data "$out/street" --out "$out/run" --eval
echo
echo "-- 3. the same frames without BA and refresh (odometry poses only)"
"$bin" run --config "$root/configs/synthetic_street.yaml" --data "$out/street" --out "$out/run_vo" \
  --eval --no-preview --set ba.enabled=false --set refresh.enabled=false
echo
echo "-- 4. with and without drift correction (ground truth: the street's poses and mesh)"
/usr/bin/python3 - "$out/run/report.json" "$out/run_vo/report.json" <<'EOF'
import json, sys
runs = [("BA + refresh", json.load(open(sys.argv[1]))), ("odometry only", json.load(open(sys.argv[2])))]
print(f"{'':16}{'ATE [m]':>9}{'RPE [%]':>9}{'surface mean [mm]':>19}{'p90 [mm]':>10}{'frames/s':>10}{'refreshes':>11}")
for name, r in runs:
    e = r.get("eval", {})
    s = e.get("surface", {})
    print(f"{name:16}{e.get('ate_rmse_m', float('nan')):9.3f}{100 * e.get('rpe_trans_per_m', float('nan')):9.2f}"
          f"{1e3 * s.get('accuracy_mean_m', float('nan')):19.1f}{1e3 * s.get('accuracy_p90_m', float('nan')):10.1f}"
          f"{r['frames_per_s']:10.1f}{r['refreshes']:11d}")
EOF
if [ -d "$data/kitti-06-stereo-51" ]; then
  echo
  echo "-- 5. real data: KITTI 06 (51 stereo frames), evaluated against its poses.txt"
  "$bin" run --config "$root/configs/kitti_stereo.yaml" --data "$data/kitti-06-stereo-51" \
    --out "$out/kitti06" --eval
fi
echo
echo "Outputs (each folder: mesh.ply, map.vdb, trajectory.tum.txt, trajectory.kitti.txt,"
echo "  report.json, preview.png, trajectory.png):"
echo "  $out/run      the street with BA + refresh"
echo "  $out/run_vo   the street, odometry only"
if [ -d "$out/kitti06" ]; then echo "  $out/kitti06  KITTI 06"; fi
echo "Demo took $(( $(date +%s) - start )) s."
