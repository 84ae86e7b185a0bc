#!/usr/bin/env bash
# The rmorph CLI contract (DESIGN.md §6): bad arguments exit 2 with the usage, bad files exit 1 with one
# line naming the problem, --json is machine-readable. Usage: cli_contract.sh RMORPH MODEL EXAMPLE WORKDIR [quick]
# "quick" (the sanitizer build, 10–50 times slower): everything but the model built from registered mm
# examples and what uses it (its fits, the statismo round trip), about 210 s of the 397 s a sanitized run
# took alone; the Release run does them all, and the sanitized Catch suite covers EM and statismo.
set -u
rmorph=$1 model=$2 example=$3 work=$4 quick=${5:-}
rm -rf "$work" && mkdir -p "$work"
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }

# expect CODE LINES-ON-STDERR PATTERN -- command...   (LINES: exact count, or '-' for any)
expect() {
  local code=$1 lines=$2 pattern=$3; shift 4
  "$@" >"$work/out" 2>"$work/err"; local got=$?
  [ "$got" = "$code" ] || fail "$* exited $got, expected $code; stderr: $(cat "$work/err")"
  if [ "$lines" != "-" ]; then
    local n; n=$(wc -l <"$work/err")
    [ "$n" = "$lines" ] || fail "$*: $n lines on stderr, expected $lines: $(cat "$work/err")"
  fi
  grep -q -- "$pattern" "$work/err" "$work/out" || fail "$*: output lacks '$pattern': $(cat "$work/err")"
}

expect 2 - "Usage" -- "$rmorph"
expect 2 - "Usage" -- "$rmorph" frobnicate
expect 2 - "FILE" -- "$rmorph" info
expect 2 - "Usage" -- "$rmorph" info "$model" --bogus
expect 2 - "Usage" -- "$rmorph" default-model
expect 2 - "Usage" -- "$rmorph" default-model --out "$work/x.glb" --components 0
expect 0 - "Usage" -- "$rmorph" --help

: >"$work/empty.glb"
expect 1 1 "empty.glb: empty file" -- "$rmorph" info "$work/empty.glb"
expect 1 1 "nope.glb: cannot open" -- "$rmorph" info "$work/nope.glb"
head -c 1000 "$model" >"$work/truncated.glb"
expect 1 1 "truncated.glb" -- "$rmorph" info "$work/truncated.glb"
# Meshes: a good PLY is described; a truncated one, a NaN vertex and an index out of range are named.
cp "$example" "$work/scan.ply"
expect 0 - "observed" -- "$rmorph" info "$work/scan.ply"
"$rmorph" info "$work/scan.ply" --json | grep -q '"kind": "mesh"' || fail "info --json on a PLY lacks kind mesh"
head -c 5000 "$example" >"$work/cut.ply"
expect 1 1 "cut.ply: truncated" -- "$rmorph" info "$work/cut.ply"
ply_header='ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n'
printf "${ply_header}0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n" >"$work/nan.ply"
expect 1 1 "nan.ply: vertex 1 has a NaN coordinate" -- "$rmorph" info "$work/nan.ply"
printf "${ply_header}0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n" >"$work/index.ply"
expect 1 1 "index.ply: .*9" -- "$rmorph" info "$work/index.ply"
# Other mesh formats: a good OBJ and STL are described; a bad OBJ and a truncated STL are named.
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' >"$work/tri.obj"
expect 0 - "OBJ mesh" -- "$rmorph" info "$work/tri.obj"
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n' >"$work/bad.obj"
expect 1 1 "bad.obj: line 4: face refers to vertex 4 but there are 3" -- "$rmorph" info "$work/bad.obj"
printf 'solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n' >"$work/tri.stl"
expect 0 - "STL mesh" -- "$rmorph" info "$work/tri.stl"
head -c 60 "$work/tri.stl" >"$work/cut.stl"
expect 1 1 "cut.stl: line" -- "$rmorph" info "$work/cut.stl"
# A GLB rmorph writes for a mesh is described as a glTF mesh; convert round-trips formats.
expect 0 - "wrote" -- "$rmorph" convert "$work/tri.obj" "$work/tri.glb"
expect 0 - "glTF mesh" -- "$rmorph" info "$work/tri.glb"
expect 1 1 "tri.xyz: cannot write" -- "$rmorph" convert "$work/tri.obj" "$work/tri.xyz"
[ ! -e "$work/tri.xyz" ] || fail "a failed convert left an output file"
# A PLY renamed .glb is still read as what it is; a GLB that is a mesh, not a model, is refused.
printf 'glTF garbage that is not a model at all.......' >"$work/garbage.glb"
expect 1 1 "garbage.glb" -- "$rmorph" info "$work/garbage.glb"

expect 0 - "vertices" -- "$rmorph" info "$model"
"$rmorph" info "$model" --json >"$work/info.json" 2>/dev/null || fail "info --json failed"
for key in vertices triangles shape_components texture_components sigma2_shape sigma2_texture df_shape \
           df_texture variance_sum_shape unit; do
  grep -q "\"$key\"" "$work/info.json" || fail "info --json lacks $key"
done
node -e 'const j = JSON.parse(require("fs").readFileSync(process.argv[1], "utf8"));
  if (!(j.vertices > 1000 && j.shape_components >= 2 && j.df_shape > 0 && j.df_shape < j.shape_components &&
        j.sigma2_shape > 0 && j.unit === "m")) { console.error(JSON.stringify(j)); process.exit(1); }' \
  "$work/info.json" || fail "info --json values are implausible"

# A failed write never replaces a good file: an unwritable output directory leaves nothing behind.
expect 1 1 "cannot write" -- "$rmorph" default-model --out "$work/no/such/dir/m.glb" --heldout 3

# synth then build: a small data set, a model from its complete faces (one topology), and the errors.
expect 0 - "wrote 3 scans" -- "$rmorph" synth --out "$work/ds" --count 3 --seed 5 --vertices 4000:5000
for f in dataset.json reference.ply scan_0000.ply scan_0000.truth.bin scan_0000.truth.json scan_0000.face.ply; do
  [ -f "$work/ds/$f" ] || fail "synth did not write $f"
done
expect 2 - "Usage" -- "$rmorph" synth --out "$work/ds2" --vertices 5:3
expect 0 - "wrote" -- "$rmorph" build "$work"/ds/scan_000*.face.ply --out "$work/built.glb" --sigma2 0.000001 \
  --report "$work/build.json"
grep -q '"shape"' "$work/build.json" || fail "build --report lacks the shape model"
expect 0 - "vertices" -- "$rmorph" info "$work/built.glb"
expect 1 1 "scan_0001.ply has" -- "$rmorph" build "$work/ds/scan_0000.ply" "$work/ds/scan_0001.ply" --out "$work/bad.glb"
[ ! -e "$work/bad.glb" ] || fail "a failed build left an output file"
expect 2 - "Usage" -- "$rmorph" build "$work/ds/scan_0000.face.ply" --out "$work/one.glb" --sigma2 nonsense
# A vertex that no example observes (vertex 3 of these quads; valid = 0 everywhere) is refused, by name,
# and so is one only held-out examples observe; nothing is written.
quad() {  # FILE Z VALID3: two triangles, vertex 3's valid flag VALID3
  printf 'ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n%s\n%s\n%s\n%s\n0 0 %s 1\n1 0 0 1\n0 1 0 1\n1 1 %s %s\n3 0 1 2\n3 1 3 2\n' \
    "property uchar valid" "element face 2" "property list uchar int vertex_indices" "end_header" "$2" "$2" "$3" >"$1"
}
for i in 0 1 2; do quad "$work/quad$i.ply" "0.$i" 0; done
quad "$work/quad_full.ply" 0.5 1
expect 1 1 "vertex 3 is missing in every example" -- "$rmorph" build "$work"/quad[0-2].ply --out "$work/quad.glb" \
  --sigma2 0.001
expect 1 1 "missing in every training example" -- "$rmorph" build "$work"/quad[0-2].ply "$work/quad_full.ply" \
  --out "$work/quad.glb" --sigma2 heldout
[ ! -e "$work/quad.glb" ] || fail "a refused build left an output file"
expect 0 - "wrote" -- "$rmorph" build "$work/quad_full.ply" "$work"/quad[0-2].ply --out "$work/quad.glb" --sigma2 heldout

if [ "$quick" != quick ]; then
# Issue 17 item 2: registered examples in millimetres (holes marked by valid = 0, vertex colours) give a
# model in mm, not one labelled "m" that no fit could use; --unit overrides; then that model fits a scan.
expect 0 - "wrote 1 scans" -- "$rmorph" synth --out "$work/reg0" --count 1 --seed 8 --source ict --unit mm \
  --missing 0 --registered --vertices 2000:3000
# Six examples, three components, three folds: enough for the check; with eleven examples, six
# components and four folds the two builds below took 297 s and 215 s sanitized (16 s and 14.5 s Release).
expect 0 - "wrote 5 scans" -- "$rmorph" synth --out "$work/reg" --count 5 --seed 7 --source ict --unit mm \
  --missing 0.45 --registered --vertices 2000:3000
expect 0 - "unit is mm, guessed" -- "$rmorph" build "$work/reg0/scan_0000.example.ply" "$work"/reg/scan_*.example.ply \
  --out "$work/reg.glb" --components 3 --folds 3
"$rmorph" info "$work/reg.glb" --json >"$work/reg.json" || fail "info of the mm model"
# sigma2 in mm^2 (13.1 with these six examples): a plausibility bound; the unit label is the check.
node -e 'const j = JSON.parse(require("fs").readFileSync(process.argv[1], "utf8"));
  if (!(j.unit === "mm" && j.sigma2_shape > 0.001 && j.sigma2_shape < 100)) { console.error(JSON.stringify(j)); process.exit(1); }' \
  "$work/reg.json" || fail "the mm examples' model is not in mm with a sigma2 in mm^2"
expect 0 - "unit is m, given" -- "$rmorph" build "$work/reg0/scan_0000.example.ply" "$work"/reg/scan_*.example.ply \
  --out "$work/reg_m.glb" --sigma2 0.1 --sigma2-texture 0.01 --unit m --components 3
expect 0 - "wrote" -- "$rmorph" fit --model "$work/reg.glb" "$work/reg/scan_0001.ply" --out "$work/reg_fit.glb" --iterations 10
expect 2 - "Usage" -- "$rmorph" build "$work"/reg/scan_*.example.ply --out "$work/x.glb" --unit furlong
else
  echo "cli contract (quick): the registered-mm build, its fit and the statismo round trip are left to the Release run"
fi

# fit and correspond: the model of the scans' own faces fitted to a scan.
expect 0 - "wrote" -- "$rmorph" fit --model "$work/built.glb" "$work/ds/scan_0001.ply" --out "$work/fit.glb" \
  --report "$work/fit.json" --iterations 10
grep -q '"alpha"' "$work/fit.json" || fail "fit --report lacks the coefficients"
expect 0 - "wrote" -- "$rmorph" fit --model "$work/built.glb" "$work/ds/scan_0001.ply" --out "$work/done.glb" --complete
expect 0 - "vertices" -- "$rmorph" info "$work/fit.glb"
expect 2 - "Usage" -- "$rmorph" fit --model "$work/built.glb" "$work/ds/scan_0001.ply" --out "$work/x.glb" --sigma2 -1
expect 1 1 "nan.ply: vertex 1 has a NaN coordinate" -- "$rmorph" fit --model "$work/built.glb" "$work/nan.ply" --out "$work/x.glb"
[ ! -e "$work/x.glb" ] || fail "a failed fit left an output file"
expect 1 1 "scan.ply" -- "$rmorph" fit --model "$work/scan.ply" "$work/ds/scan_0001.ply" --out "$work/x.glb"
expect 0 - "wrote" -- "$rmorph" correspond --model "$work/built.glb" "$work/ds/scan_0002.ply" --out "$work/warped.ply" \
  --report "$work/corr.json"
grep -q '"found_fraction"' "$work/corr.json" || fail "correspond --report lacks the fraction found"
expect 0 - "observed" -- "$rmorph" info "$work/warped.ply"
expect 0 - "wrote" -- "$rmorph" correspond --reference "$work/ds/reference.ply" "$work/ds/scan_0002.ply" --out "$work/w2.ply"
expect 0 - "fit+refine" -- "$rmorph" correspond --model "$work/built.glb" "$work/ds/scan_0002.ply" --out "$work/wr.ply" \
  --method fit+refine --report "$work/corr_refine.json"
grep -q '"refine_steps"' "$work/corr_refine.json" || fail "correspond --method fit+refine: the report lacks the refinement"
expect 0 - "fit+refine" -- "$rmorph" correspond --reference "$work/ds/reference.ply" "$work/ds/scan_0002.ply" \
  --out "$work/wr2.ply" --method fit+refine
expect 2 - "Usage" -- "$rmorph" correspond "$work/ds/scan_0002.ply" --out "$work/w3.ply"
expect 2 - "Usage" -- "$rmorph" correspond --model "$work/built.glb" "$work/ds/scan_0002.ply" --out "$work/w3.ply" --method bogus
expect 1 1 "cut.ply: truncated" -- "$rmorph" correspond --model "$work/built.glb" "$work/cut.ply" --out "$work/w3.ply"
[ ! -e "$work/w3.ply" ] || fail "a failed correspond left an output file"

# eval: the measures against the number of components; a mesh in the model's topology is taken as it is.
expect 0 - "generalization" -- "$rmorph" eval --model "$work/built.glb" --test "$work/ds/scan_0002.ply" "$work/warped.ply" \
  --samples 20
"$rmorph" info "$work/built.glb" --json >"$work/built_info.json" || fail "info --json of the built model"
"$rmorph" eval --model "$work/built.glb" --test "$work/ds/scan_0002.ply" "$work/warped.ply" --samples 20 --json \
  --training "$work"/ds/scan_000*.face.ply >"$work/eval.json" 2>"$work/eval.err" || fail "eval --json exited $?: $(cat "$work/eval.err")"
node -e 'const j = JSON.parse(require("fs").readFileSync(process.argv[1], "utf8"));
  const r = j.by_components, bad = [];
  if (r.length !== j.shape_components || r[0].components !== 1) bad.push("M is not 1..k");
  for (let i = 1; i < r.length; i++) if (!(r[i].compactness_mm2 >= r[i - 1].compactness_mm2)) bad.push("compactness decreases");
  if (Math.abs(r[r.length - 1].compactness_fraction - 1) > 1e-9) bad.push("compactness does not reach 1");
  if (!(r[r.length - 1].generalization_mm <= r[0].generalization_mm)) bad.push("generalization grows with M");
  if (!r.every(x => x.specificity_mm > 0)) bad.push("specificity missing");
  if (j.specificity_against !== "training examples") bad.push("specificity against " + j.specificity_against);
  if (j.test.length !== 2 || j.test[0].as_given || !j.test[1].as_given) bad.push("test scans: " + JSON.stringify(j.test));
  if (!(j.test[0].fit_rms_mm > 0 && j.test[0].found_fraction > 0.3)) bad.push("fit of the test scan: " + JSON.stringify(j.test[0]));
  // Independent: C(k) is the variance sum that info reports (model unit^2, here m^2); df and sigma2 too.
  const info = JSON.parse(require("fs").readFileSync(process.argv[2], "utf8"));
  const mm2 = info.unit === "m" ? 1e6 : info.unit === "mm" ? 1 : NaN;
  if (!(Math.abs(r[r.length - 1].compactness_mm2 - info.variance_sum_shape * mm2) <= 1e-9 * info.variance_sum_shape * mm2))
    bad.push(`compactness ${r[r.length - 1].compactness_mm2} mm^2, info variance sum ${info.variance_sum_shape} ${info.unit}^2`);
  if (!(Math.abs(j.df_shape - info.df_shape) < 1e-9 && Math.abs(j.sigma2_shape_mm2 - info.sigma2_shape * mm2) < 1e-9 * mm2))
    bad.push("df or sigma2 differ from info");
  if (bad.length) { console.error(bad.join("; ")); process.exit(1); }' "$work/eval.json" "$work/built_info.json" || fail "eval --json: wrong figures"
expect 2 - "Usage" -- "$rmorph" eval --model "$work/built.glb" --samples 0
expect 2 - "Usage" -- "$rmorph" eval --test "$work/ds/scan_0002.ply"
expect 2 - "Usage" -- "$rmorph" eval --model "$work/built.glb" --method closest-mean
expect 1 1 "nope.glb: cannot open" -- "$rmorph" eval --model "$work/nope.glb"
expect 1 1 "scan_0002.ply: .* vertices, the model has" -- "$rmorph" eval --model "$work/built.glb" --training "$work/ds/scan_0002.ply"
expect 1 1 "cut.ply: truncated" -- "$rmorph" eval --model "$work/built.glb" --test "$work/cut.ply"
expect 1 1 "nan.ply: vertex 1 has a NaN coordinate" -- "$rmorph" eval --model "$work/built.glb" --test "$work/nan.ply"
expect 1 1 "scan.ply" -- "$rmorph" eval --model "$work/scan.ply" --test "$work/ds/scan_0002.ply"

# export one face: the mean, the fitted face of fit.json, its caricature (mean + 2 (face - mean)).
expect 0 - "the mean face" -- "$rmorph" export --model "$work/built.glb" --out "$work/mean.obj"
expect 0 - "the face of fit.json" -- "$rmorph" export --model "$work/built.glb" --coefficients "$work/fit.json" --out "$work/face.obj"
expect 0 - "x 2" -- "$rmorph" export --model "$work/built.glb" --coefficients "$work/fit.json" --caricature 2 --out "$work/car.obj"
node -e 'const fs = require("fs");
  const v = f => fs.readFileSync(f, "utf8").split("\n").filter(l => l.startsWith("v ")).map(l => l.split(/\s+/).slice(1, 4).map(Number));
  const [m, f, c] = process.argv.slice(1).map(v);
  if (!(m.length > 1000 && f.length === m.length && c.length === m.length)) { console.error("vertex counts"); process.exit(1); }
  let worst = 0, moved = 0;
  for (let i = 0; i < m.length; i++) for (let k = 0; k < 3; k++) {
    worst = Math.max(worst, Math.abs(c[i][k] - (2 * f[i][k] - m[i][k])));
    moved = Math.max(moved, Math.abs(f[i][k] - m[i][k]));
  }
  if (!(moved > 1e-4 && worst < 1e-5 * Math.max(1, moved) + 1e-6)) { console.error(`moved ${moved}, caricature off by ${worst}`); process.exit(1); }
  ' "$work/mean.obj" "$work/face.obj" "$work/car.obj" || fail "export: the caricature is not mean + 2 (face - mean)"
expect 0 - "wrote" -- "$rmorph" export --model "$work/built.glb" --coefficients "$work/fit.json" --out "$work/face.glb" --draco
expect 0 - "glTF mesh" -- "$rmorph" info "$work/face.glb"
expect 1 1 "needs --coefficients" -- "$rmorph" export --model "$work/built.glb" --caricature 2 --out "$work/x.ply"
expect 1 1 "write one face" -- "$rmorph" export --model "$work/built.glb" --coefficients "$work/fit.json" --out "$work/x.h5"
echo '{"alpha": [1, 2, 3, 4]}' >"$work/bad_coef.json"
expect 1 1 'bad_coef.json: "alpha" must be an array of' -- "$rmorph" export --model "$work/built.glb" --coefficients "$work/bad_coef.json" --out "$work/x.ply"
echo 'not json' >"$work/notjson.json"
expect 1 1 "notjson.json: not JSON" -- "$rmorph" export --model "$work/built.glb" --coefficients "$work/notjson.json" --out "$work/x.ply"
[ ! -e "$work/x.ply" ] && [ ! -e "$work/x.h5" ] || fail "a failed export left an output file"

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
if [ "$quick" != quick ]; then
# Statismo (issue 19): the mm model of the registered examples exported as statismo 0.9 and imported
# again is the same model; the imported model fits a scan with --complete; broken .h5 files are named.
expect 0 - "wrote statismo 0.9" -- "$rmorph" export --model "$work/reg.glb" --out "$work/reg.h5"
expect 0 - "wrote model" -- "$rmorph" import "$work/reg.h5" --out "$work/reg_back.glb"
"$rmorph" info "$work/reg_back.glb" --json >"$work/reg_back.json" || fail "info of the imported model"
node -e 'const [a, b] = process.argv.slice(1).map(f => JSON.parse(require("fs").readFileSync(f, "utf8")));
  const close = (x, y) => Math.abs(x - y) <= 1e-5 * (1 + Math.abs(x));
  if (!(a.unit === b.unit && a.vertices === b.vertices && a.shape_components === b.shape_components &&
        a.texture_components === b.texture_components && close(a.sigma2_shape, b.sigma2_shape) &&
        close(a.variance_sum_shape, b.variance_sum_shape) && close(a.sigma2_texture, b.sigma2_texture))) {
    console.error(JSON.stringify([a, b])); process.exit(1); }' "$work/reg.json" "$work/reg_back.json" ||
  fail "export → import changed the model"
expect 0 - "wrote" -- "$rmorph" fit --model "$work/reg_back.glb" "$work/reg/scan_0001.ply" --out "$work/reg_h5_fit.glb" \
  --iterations 10 --complete
expect 0 - "wrote model" -- "$rmorph" export --model "$work/reg.glb" --out "$work/reg_copy.glb"
fi
expect 1 1 "bad_truncated.h5: " -- "$rmorph" import "$here/../../../tests/data/statismo/bad_truncated.h5" --out "$work/t.glb"
expect 1 1 "bad_nan_mean.h5: shape/model/mean\[7\] is not finite" -- \
  "$rmorph" import "$here/../../../tests/data/statismo/bad_nan_mean.h5" --out "$work/t.glb"
expect 1 1 "scan.ply: not an HDF5 file" -- "$rmorph" import "$work/scan.ply" --out "$work/t.glb"
[ ! -e "$work/t.glb" ] || fail "a failed import left an output file"
expect 1 1 "written as .glb" -- "$rmorph" import "$work/reg.h5" --out "$work/t.ply"
expect 1 1 "applies to .glb" -- "$rmorph" export --model "$work/built.glb" --out "$work/t.h5" --draco
expect 1 1 "exported as .h5" -- "$rmorph" export --model "$work/built.glb" --out "$work/t.stl"
expect 2 - "Usage" -- "$rmorph" import "$work/reg.h5" --out "$work/t.glb" --unit furlong
momo="$here/../../../../shared/data/statismo/random-momo.h5"
if [ -f "$momo" ]; then
  expect 0 - "10 expression components" -- "$rmorph" import "$momo" --out "$work/momo.glb"
  expect 0 - "expression components" -- "$rmorph" info "$work/momo.glb"
else
  echo "skipped: $momo is absent (../shared/data/statismo)"
fi

[ "$failures" = 0 ] && echo "cli contract: all checks passed"
exit "$failures"
