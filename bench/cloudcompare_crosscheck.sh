#!/usr/bin/env bash
# Cross-checks `dualgrid eval surface` against CloudCompare's C2M_DIST on one pair of meshes:
# the synthetic room's GT mesh (reference) and a copy with vertices perturbed by N(0, 5 mm).
# Both compute the distance of each vertex of the compared mesh to the nearest reference triangle
# (our "accuracy" direction). Needs `scripts/install-deps.sh --bench` and a DG_BENCH=ON build:
#   make build CMAKE_ARGS=-DDG_BENCH=ON && bench/cloudcompare_crosscheck.sh [build]
set -euo pipefail
build=${1:-build}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
command -v CloudCompare >/dev/null || { echo "CloudCompare not installed (scripts/install-deps.sh --bench)"; exit 1; }

"$build/bin/dualgrid" synth --scene room --frames 1 --out "$work/room" >/dev/null
"$build/bin/dg_perturb_mesh" "$work/room/gt_mesh.ply" "$work/rec.ply" 0.005 7 --cloud "$work/rec_cloud.ply"

"$build/bin/dualgrid" eval surface --gt "$work/room/gt_mesh.ply" --mesh "$work/rec.ply" \
  --out "$work/eval" --no-plots --samples 100000 >/dev/null
ours=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['accuracy']['mean_m'])" "$work/eval/surface.json")

cd "$work"
QT_QPA_PLATFORM=offscreen CloudCompare -SILENT -NO_TIMESTAMP -C_EXPORT_FMT ASC -M_EXPORT_FMT PLY \
  -O rec_cloud.ply -O room/gt_mesh.ply -C2M_DIST -SAVE_CLOUDS FILE cc.asc > cc.log 2>&1 || { cat cc.log; exit 1; }
# The exported cloud's last column is the (signed) C2M distance; we compare unsigned means.
cc=$(/usr/bin/python3 -c "
import sys
vals=[abs(float(l.split()[-1])) for l in open(sys.argv[1]) if l.strip() and not l.startswith('//')]
print(sum(vals)/len(vals))" "$work/cc.asc")
/usr/bin/python3 - "$ours" "$cc" <<'PY'
import sys
ours, cc = float(sys.argv[1]), float(sys.argv[2])
rel = abs(ours - cc) / cc
print(f"mean C2M distance: dualgrid {ours*1e3:.4f} mm, CloudCompare {cc*1e3:.4f} mm, relative difference {100*rel:.3f} %")
sys.exit(0 if rel <= 0.01 else 1)
PY
