#!/usr/bin/env bash
# Every command on the real scans of ../shared/data/scans (issue 17): info, convert, fit, fit --complete,
# correspond, and train on three of them, each in its own unit and axes, with the default model; then the
# figures (rmorph_measure_real): distance scan → fit and, for james, the 51 landmarks off the jaw line, and
# the same for each scan's face crop (a 100 mm ball about the nose tip) fitted as a face-only scan.
# Thresholds are the figures measured when this was written, with a margin (stated per check).
# Usage: real_scans.sh RMORPH MEASURE MODEL.glb SCANS_DIR ICT_LANDMARKS.json WORKDIR [quick]
# "quick" (the sanitizer build, ten times slower): every scan through info and convert (the readers on
# real files), the fits on fran only, no figures.
# Exits 77 (CTest: skipped) when SCANS_DIR is absent, as in a user's clone: never a silent pass.
set -u
rmorph=$1 measure=$2 model=$3 scans=$4 landmarks=$5 work=$6 quick=${7:-}
if [ ! -d "$scans" ]; then
  echo "SKIPPED: the real scans ($scans) are not here (a user's clone has no ../shared)"
  exit 77
fi
rm -rf "$work" && mkdir -p "$work"
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }

# name, file, what the scan is (README of the scans)
files=(james/james.obj fran/fran_cut.obj demoface/DemoFace_10K.obj marble-bust/marble_bust_01_1k.gltf
       demosthenes/demosthenes-low-res.obj)
for f in "${files[@]}"; do
  [ -f "$scans/$f" ] || fail "missing $scans/$f"
done

for f in "${files[@]}"; do
  path="$scans/$f" stem=$(basename "${f%.*}")
  "$rmorph" info "$path" >"$work/$stem.info" 2>&1 || fail "info $f exited $?: $(tail -1 "$work/$stem.info")"
  grep -q "vertices" "$work/$stem.info" || fail "info $f printed no vertex count"
  "$rmorph" convert "$path" "$work/$stem.ply" 2>"$work/$stem.convert.err" || fail "convert $f: $(cat "$work/$stem.convert.err")"
  [ -n "$quick" ] && [ "$stem" != fran_cut ] && continue
  "$rmorph" fit --model "$model" "$path" --out "$work/$stem.fit.glb" --report "$work/$stem.fit.json" \
    2>"$work/$stem.fit.err" || fail "fit $f exited $?: $(tail -1 "$work/$stem.fit.err")"
  "$rmorph" fit --model "$model" "$path" --out "$work/$stem.done.glb" --complete 2>"$work/$stem.done.err" \
    || fail "fit --complete $f exited $?: $(tail -1 "$work/$stem.done.err")"
  "$rmorph" correspond --model "$model" "$path" --out "$work/$stem.warped.ply" --report "$work/$stem.corr.json" \
    --method fit-only 2>"$work/$stem.corr.err" || fail "correspond --method fit-only $f exited $?: $(tail -1 "$work/$stem.corr.err")"
  # The default, the shape-only refinement (fit+refine): on the fit's overlap it brings the surface at
  # least 2x closer to the scan (measured: RMS 0.75-1.28 mm before, 0.28-0.39 mm after).
  "$rmorph" correspond --model "$model" "$path" --out "$work/$stem.refined.ply" \
    --report "$work/$stem.refine.json" 2>"$work/$stem.refine.err" \
    || fail "correspond $f exited $?: $(tail -1 "$work/$stem.refine.err")"
  grep -q "fit+refine" "$work/$stem.refine.err" || fail "correspond $f: the default method is not fit+refine"
  node -e 'const s = JSON.parse(require("fs").readFileSync(process.argv[1])).refine_steps;
    const a = s[0].rms_mm, b = s[s.length - 1].rms_mm;
    if (!(b < 0.5 * a)) { console.error(`RMS ${a} mm -> ${b} mm`); process.exit(1); }' "$work/$stem.refine.json" \
    || fail "fit+refine $f: the refinement did not bring the surface closer to the scan"
  # The warnings: a good fit of a real face has none (stderr and the report agree).
  if grep -q "warning" "$work/$stem.fit.err"; then fail "fit $f warned: $(grep warning "$work/$stem.fit.err")"; fi
  grep -q '"warnings": \[\]' "$work/$stem.fit.json" || fail "fit $f report has warnings"
  # How many scale hypotheses the alignment searched: the unit guess alone for the scans in a unit, all
  # three for Demosthenes (no unit: 2.7 units tall).
  want=1; [ "$stem" = demosthenes-low-res ] && want=3
  node -e 'const a = JSON.parse(require("fs").readFileSync(process.argv[1])).alignment;
    if (a.hypotheses !== Number(process.argv[2])) { console.error(`${a.hypotheses} hypotheses (${a.scale_source})`); process.exit(1); }' \
    "$work/$stem.fit.json" "$want" || fail "fit $f: not $want scale hypotheses searched"
done
# Colour from textures in separate files: james (OBJ + MTL + JPG) and the bust (glTF + .bin + JPG).
grep -q "colours    yes" "$work/james.info" || fail "james: no colour from its MTL texture"
grep -q "colours    yes" "$work/marble_bust_01_1k.info" || fail "marble bust: no colour from its external texture"

if [ -n "$quick" ]; then
  [ $failures = 0 ] && echo "real scans (quick): all checks passed"
  exit $((failures > 0))
fi

# train on three real scans, one iteration (the loop runs on real data; its quality is issue 18's).
"$rmorph" train "$scans/james/james.obj" "$scans/fran/fran_cut.obj" "$scans/demoface/DemoFace_10K.obj" \
  --out "$work/trained.glb" --iterations 1 --reference "$scans/james/james.obj" --report "$work/train.json" \
  2>"$work/train.err" || fail "train on real scans exited $?: $(tail -2 "$work/train.err")"

# The figures: RMS scan → fit over the scan's vertices within 10 mm (model mm), the median on the overlap,
# the landmarks of james.
# Each scan's 100 mm ball about the nose tip its fit found (the face crop of 3D face recognition) is also
# fitted again from nothing as a face-only scan (--face-crop).
"$measure" "$model" "${files[@]/#/$scans/}" --model-landmarks "$landmarks" --face-crop 100 --json "$work/measure.json" \
  | tee "$work/measure.txt" || fail "measure exited $?"
node -e '
const rows = JSON.parse(require("fs").readFileSync(process.argv[1], "utf8"));
// Measured when written (default model, 80 components): james 2.85, fran 0.93, demoface 2.43, the bust
// 2.28 and Demosthenes 3.06 mm (scans with hair, ears, necks and clothes the face model does not have, so
// the RMS within 10 mm is not that of the face alone); the bound is 1.3 times that. The 51 landmarks of james: 4.45
// mm measured, the issue asks at most 5. The median distance on the overlap (scan vertices whose closest
// fit point is not on the rim of the fit), which the tail of hair does not move: 0.89, 0.55, 0.74, 0.88 and 1.10
// mm when written (21 December); the bound is 1.3 times that too.
const bound = { james: 3.7, fran_cut: 1.3, DemoFace_10K: 3.2, marble_bust_01_1k: 3.0, "demosthenes-low-res": 4.0 };
const median_bound = { james: 1.16, fran_cut: 0.72, DemoFace_10K: 0.96, marble_bust_01_1k: 1.14, "demosthenes-low-res": 1.43 };
const crop_bound = { james: 0.86, fran_cut: 1.13, DemoFace_10K: 0.9, marble_bust_01_1k: 1.03, "demosthenes-low-res": 1.5 };
const crops = [];
let bad = 0;
for (const r of rows) {
  const stem = r.scan.split("/").pop().replace(/\.[^.]+$/, "");
  if (r.error) { console.error(`FAIL: ${stem}: ${r.error}`); bad++; continue; }
  if (!(r.rms_mm <= bound[stem])) { console.error(`FAIL: ${stem}: RMS ${r.rms_mm} mm > ${bound[stem]}`); bad++; }
  if (!(r.median_overlap_mm <= median_bound[stem])) {
    console.error(`FAIL: ${stem}: overlap median ${r.median_overlap_mm} mm > ${median_bound[stem]}`); bad++;
  }
  if (!(r.matched_fraction >= 0.3)) { console.error(`FAIL: ${stem}: matched ${r.matched_fraction}`); bad++; }
  if (stem === "james" && !(r.landmarks51_mm <= 5.0)) { console.error(`FAIL: james landmarks ${r.landmarks51_mm} mm`); bad++; }
  // The face crop: fitted with no warning (before 21 December the unitless Demosthenes crop was warned as
  // misplaced), its RMS within 1.3 times what was measured then (0.66, 0.87, 0.69, 0.79, 1.15 mm).
  const c = r.face_crop;
  if (!c || c.error) { console.error(`FAIL: ${stem} face crop: ${c ? c.error : "not measured"}`); bad++; continue; }
  if (c.warnings.length) { console.error(`FAIL: ${stem} face crop warned: ${c.warnings.join("; ")}`); bad++; }
  if (!(c.rms_mm <= crop_bound[stem])) { console.error(`FAIL: ${stem} face crop: RMS ${c.rms_mm} mm > ${crop_bound[stem]}`); bad++; }
  crops.push(c.rms_mm);
}
// The target of issue 17 for real faces, on the five face-only crops: median RMS at most 1.0 mm.
crops.sort((a, b) => a - b);
const crop_median = crops.length === 5 ? crops[2] : NaN;
if (!(crop_median <= 1.0)) { console.error(`FAIL: face crops: median RMS ${crop_median} mm > 1.0`); bad++; }
process.exit(bad ? 1 : 0);' "$work/measure.json" || fail "figures out of bounds (see above)"

# The same scans' 120 mm face crops rescaled into no standard unit (200 mm become 1.25 units), as
# photogrammetry writes a face: each fits, with no warning. The skip of the size hypotheses
# (AlignOptions::scale_search_overlap) must not take them: read as inches, three lie whole on the face at
# 0.12 of its size, and a first form of the skip kept that placement (the fit then matched nothing).
"$measure" "$model" "${files[@]/#/$scans/}" --model-landmarks "$landmarks" --face-crop 120 --face-crop-unitless \
  --json "$work/measure_unitless.json" >"$work/measure_unitless.txt" || fail "measure (unitless crops) exited $?"
node -e '
let bad = 0;
for (const r of JSON.parse(require("fs").readFileSync(process.argv[1], "utf8"))) {
  const stem = r.scan.split("/").pop(), c = r.face_crop;
  if (!c || c.error) { console.error(`FAIL: ${stem} unitless crop: ${c ? c.error : "not measured"}`); bad++; continue; }
  if (c.warnings.length) { console.error(`FAIL: ${stem} unitless crop warned: ${c.warnings.join("; ")}`); bad++; }
  if (!(c.rms_mm <= 1.5)) { console.error(`FAIL: ${stem} unitless crop: RMS ${c.rms_mm} mm`); bad++; }
}
process.exit(bad ? 1 : 0);' "$work/measure_unitless.json" || fail "unitless face crops (see above)"

[ $failures = 0 ] && echo "real scans: all checks passed"
exit $((failures > 0))
