#!/usr/bin/env bash
# `rmorph eval` against rmorph_measure_model (tools/bench/measure_model.cpp: the same measures computed
# apart from core/eval, by an LDLT solve and another random generator): a model built from 7 generated
# faces, measured on 3 held-out ones (issue 20). Compactness must agree to 1e-9, generalization to 1e-5
# (float32 reconstruction against double), specificity to 10 % (1,000 random faces each, different draws).
# Usage: eval_figures.sh RMORPH MEASURE_MODEL WORKDIR [quick]
# "quick" (the sanitizer build): 100 random faces, and specificity is not compared (its sampling error at
# 100 draws is about the 10 % allowed); compactness and generalization are compared as above.
set -euo pipefail
rmorph=$1 measure=$2 work=$3 quick=${4:-}
samples=1000 spec_tol=0.1
[ "$quick" = quick ] && samples=100 spec_tol=Infinity
rm -rf "$work" && mkdir -p "$work"
fail() { echo "eval_figures: $*" >&2; exit 1; }
"$rmorph" synth --out "$work/ds" --count 10 --seed 21 --vertices 3000:3000 >/dev/null || fail "synth"
train=("$work"/ds/scan_000[0-6].face.ply) test=("$work"/ds/scan_000[7-9].face.ply)
"$rmorph" build "${train[@]}" --out "$work/m.glb" --sigma2 0.000001 >/dev/null || fail "build"
"$rmorph" eval --model "$work/m.glb" --test "${test[@]}" --training "${train[@]}" --samples "$samples" --json \
  >"$work/eval.json" || fail "eval exited $?"
"$measure" "$work/m.glb" --test "${test[@]}" --training "${train[@]}" --samples "$samples" --json "$work/measure.json" \
  >/dev/null || fail "measure exited $?"
node -e 'const fs = require("fs");
  const e = JSON.parse(fs.readFileSync(process.argv[1], "utf8")).by_components;
  const m = new Map(JSON.parse(fs.readFileSync(process.argv[2], "utf8")).by_components.map((r) => [r.components, r]));
  const bad = [];
  const rel = (a, b) => Math.abs(a - b) / Math.max(Math.abs(b), 1e-300);
  for (const r of e) {
    const q = m.get(r.components);
    if (!q) { bad.push(`M = ${r.components} missing`); continue; }
    if (rel(r.compactness_mm2, q.compactness_mm2) > 1e-9) bad.push(`C(${r.components}) ${r.compactness_mm2} vs ${q.compactness_mm2}`);
    if (rel(r.generalization_mm, q.generalization_mm) > 1e-5) bad.push(`G(${r.components}) ${r.generalization_mm} vs ${q.generalization_mm}`);
    if (rel(r.specificity_mm, q.specificity_mm) > Number(process.argv[3])) bad.push(`S(${r.components}) ${r.specificity_mm} vs ${q.specificity_mm}`);
  }
  if (e.length < 3) bad.push(`only ${e.length} values of M`);
  const last = e[e.length - 1], q = m.get(last.components);
  console.log(`M = 1..${last.components}: C(k) ${last.compactness_mm2.toFixed(1)} mm^2; G(1) ${e[0].generalization_mm.toFixed(4)} / ${m.get(1).generalization_mm.toFixed(4)} mm, ` +
    `G(k) ${last.generalization_mm.toFixed(4)} / ${q.generalization_mm.toFixed(4)} mm; S(k) ${last.specificity_mm.toFixed(3)} / ${q.specificity_mm.toFixed(3)} mm (eval / measure)`);
  if (bad.length) { console.error(bad.join("; ")); process.exit(1); }' "$work/eval.json" "$work/measure.json" "$spec_tol" \
  || fail "rmorph eval and rmorph_measure_model disagree"
[ "$quick" = quick ] && echo "eval_figures (quick): 100 random faces, specificity not compared"
echo "eval_figures: rmorph eval reproduces rmorph_measure_model"
