#!/usr/bin/env bash
# `make demo`: the main job on an embedded default. A synthetic KITTI-like stereo street around a
# block (one lap and a bit, half resolution, noisy images so that the odometry drifts) goes through
# the whole system, `dualgrid run`: stereo VO -> dense SGBM depth -> RFusion into the primary
# grid, bundle adjustment and loop closure in the background, refresh (re-fusion of every frame
# with the corrected poses, swapped in). The same frames are run once more without BA and refresh
# (odometry only) and once with the ground-truth poses (the floor: what the dense depth allows),
# and the trajectory and surface errors of the three are printed side by side. With
# ../shared/data present, the real KITTI 06 stereo sequence follows.
set -euo pipefail
build_dir=${1:-build}
bin="$build_dir/bin/dualgrid"
root=$(cd "$(dirname "$0")/.." && pwd)
data=${DG_SHARED_DATA_DIR:-$root/../shared/data}
out=${DG_DEMO_OUT:-$root/out/demo}
frames=${DG_DEMO_FRAMES:-195}
mkdir -p "$out"
rm -rf "$out/street"  # synth writes into a folder; frames of an earlier, longer demo would stay
start=$(date +%s)

echo "== dualgrid demo =="
echo "-- 1. a synthetic stereo street around a 346 m block: $frames frames, 2 m per frame (1.1 laps),"
echo "      half KITTI resolution, image noise 4 grey levels"
/usr/bin/python3 "$root/scripts/laps_trajectory.py" --frames "$frames" --step 2.0 \
  --length 80 --width 30 --radius 20 --out "$out/block_path.txt"
"$bin" synth --scene street --trajectory "$out/block_path.txt" --frames "$frames" \
  --resolution-scale 0.5 --image-noise 4 --format kitti --out "$out/street"
echo
echo "-- 2. dualgrid run: stereo VO + RFusion + BA + loop closure + refresh (configs/synthetic_street.yaml)"
"$bin" run --config "$root/configs/synthetic_street.yaml" --data "$out/street" --out "$out/run" --eval
echo
echo "-- 3. the same frames without BA and refresh (odometry poses only)"
"$bin" run --config "$root/configs/synthetic_street.yaml" --data "$out/street" --out "$out/run_vo" \
  --eval --no-preview --set ba.enabled=false --set refresh.enabled=false
echo
echo "-- 4. the same frames fused with the ground-truth poses (the floor the dense depth allows)"
"$bin" run --config "$root/configs/synthetic_street.yaml" --data "$out/street" --out "$out/run_gt" \
  --eval --no-preview --set pose_source=supplied
echo
echo "-- 5. with and without drift correction (ground truth: the street's poses and mesh)"
/usr/bin/python3 - "$out/run/report.json" "$out/run_vo/report.json" "$out/run_gt/report.json" <<'EOF'
import json, math, sys
names = ["BA + refresh", "odometry only", "true poses"]
runs = [json.load(open(p)) for p in sys.argv[1:4]]
nan = float("nan")
def surface(r, key):
    return 1e3 * r.get("eval", {}).get("surface", {}).get(key, nan)
print(f"{'':15}{'ATE [m]':>9}{'RPE [%]':>9}{'map mean [mm]':>15}{'p90 [mm]':>10}"
      f"{'frames lost':>13}{'keyframes':>11}{'loops':>7}{'refreshes':>11}{'frames/s':>10}")
for name, r in zip(names, runs):
    e = r.get("eval", {})
    supplied = r["mode"]["pose_source"] == "supplied"
    ate = "-" if supplied else f"{e.get('ate_rmse_m', nan):.3f}"
    rpe = "-" if supplied else f"{100 * e.get('rpe_trans_per_m', nan):.2f}"
    print(f"{name:15}{ate:>9}{rpe:>9}{surface(r, 'accuracy_mean_m'):15.1f}"
          f"{surface(r, 'accuracy_p90_m'):10.1f}{r['frames_lost']:13d}{r['keyframes']:11d}"
          f"{r['loops_accepted']:7d}{r['refreshes']:11d}{r['frames_per_s']:10.1f}")
ba, vo, gt = runs
m_ba, m_vo, m_gt = (surface(r, "accuracy_mean_m") for r in runs)
p_ba, p_vo = surface(ba, "accuracy_p90_m"), surface(vo, "accuracy_p90_m")
print()
if m_ba < m_vo and p_ba < p_vo:
    print(f"Drift correction: the map's mean error {m_vo:.0f} -> {m_ba:.0f} mm "
          f"({100 * (1 - m_ba / m_vo):.0f} % lower), p90 {p_vo:.0f} -> {p_ba:.0f} mm; "
          f"the true poses give {m_gt:.0f} mm, so {m_ba / m_gt:.2f}x the floor remains.")
else:
    print(f"WARNING: drift correction did not improve the map here (mean {m_vo:.0f} -> {m_ba:.0f} "
          f"mm, p90 {p_vo:.0f} -> {p_ba:.0f} mm); please report this with {sys.argv[1]}.")
d = ba.get("map_vs_trajectory", {})
if d.get("max_shift_voxels") == 0:
    print(f"The map holds all {d['frames']} fused frames at their final poses "
          "(trajectory.tum.txt): it is the map of that trajectory.")
else:
    print(f"WARNING: the map's frames are up to {d.get('max_translation_m')} m from the final "
          "trajectory (report.json map_vs_trajectory).")
lost = ba["frames_lost"]
if lost:
    print(f"{lost} frames were lost by the tracker (no pose, not fused): report.json frames_lost.")
EOF
if [ -d "$data/kitti-06-stereo-51" ]; then
  echo
  echo "-- 6. real data: KITTI 06 (51 stereo frames), evaluated against its poses.txt"
  "$bin" run --config "$root/configs/kitti_stereo.yaml" --data "$data/kitti-06-stereo-51" \
    --out "$out/kitti06" --eval
fi
echo
echo "Outputs (each folder: mesh.ply, map.vdb, trajectory.tum.txt, trajectory.kitti.txt,"
echo "  report.json; preview.png and trajectory.png where the run drew them):"
echo "  $out/run      the block with BA + loop closure + refresh"
echo "  $out/run_vo   the block, odometry only"
echo "  $out/run_gt   the block, ground-truth poses"
if [ -d "$out/kitti06" ]; then echo "  $out/kitti06  KITTI 06"; fi
echo "Demo took $(( $(date +%s) - start )) s."
