#!/usr/bin/env bash
# Issue 7's comparison (not a unit test): rmorph synth scans, 20–50 % missing, trained by the regularized
# loop and by the plain pipeline; held-out scans for generalization. Prints the paper-style table.
# Usage: measure_learn.sh RMORPH WORKDIR [SCANS_PER_LEVEL=15] [VERTICES=3000:4500] [ITERATIONS=3] [THREADS=2]
set -eu
rmorph=$1 work=$2 per=${3:-15} verts=${4:-3000:4500} iters=${5:-3} threads=${6:-2}
mkdir -p "$work"
scans=() tests=()
seed=10
for missing in 0.2 0.3 0.4 0.5; do
  d="$work/data_$missing"
  [ -d "$d" ] || "$rmorph" synth --out "$d" --count $((per + 2)) --seed $seed --missing $missing --vertices "$verts" 2>/dev/null
  seed=$((seed + 1))
  for f in "$d"/scan_*[0-9].ply; do
    case "$f" in
      *scan_00$(printf %02d $per).ply|*scan_00$(printf %02d $((per + 1))).ply) tests+=("$f") ;;
      *) scans+=("$f") ;;
    esac
  done
done
echo "training scans: ${#scans[@]}, test scans: ${#tests[@]}"
for mode in regularized plain; do
  extra=()
  [ $mode = plain ] && extra=(--plain)
  /usr/bin/time -f "$mode: %e s wall, %M KiB" "$rmorph" train "${scans[@]}" --out "$work/$mode.glb" \
    --iterations "$iters" --threads "$threads" --truth --report "$work/$mode.json" --test "${tests[@]}" "${extra[@]}" \
    2>"$work/$mode.err" || { tail -5 "$work/$mode.err"; exit 1; }
  grep -E "iteration|wall" "$work/$mode.err" || true
done
python3 - "$work" <<'PY'
import json, sys
w = sys.argv[1]
rows = []
for mode in ("regularized", "plain"):
    j = json.load(open(f"{w}/{mode}.json"))
    f, t = j["final"], j.get("test", {})
    last = j["iterations"][-1]
    rows.append((mode, f["accepted_count"], f["df_at_noise_cv"], f["noise_cv"], f["variance_sum_shape"],
                 f.get("mean_error_mm"), f.get("mean_error_accepted_mm"), t.get("generalization_truth_mm"), t.get("generalization_observed_mm"),
                 t.get("mean_error_mm"), f.get("mean_score_final"), f.get("over_threshold_final"),
                 sum(sum(i["seconds"].values()) for i in j["iterations"])))
print("| pipeline | examples | df (eq. 7 at CV sigma2) | CV noise sigma2 (mm^2) | sum of variances (mm^2) | mean corr. error, all (mm) | mean corr. error, training set (mm) | generalization, true shapes (mm) | generalization, observed (mm) | test corr. error (mm) | artefact score (mean) | over threshold | seconds |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    print("| " + " | ".join(f"{x:.4g}" if isinstance(x, float) else str(x) for x in r) + " |")
reg, plain = rows
print(f"variance sum: regularized {100 * (1 - reg[4] / plain[4]):.1f} % smaller; df {reg[2]:.2f} vs {plain[2]:.2f}; "
      f"error ratio (all) {reg[5] / plain[5]:.2f}")
PY
