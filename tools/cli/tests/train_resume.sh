#!/usr/bin/env bash
# rmorph train end to end (issue 7): a small synth data set, a run with report, warped examples and
# truth; a run killed during its second iteration and resumed gives the same model file as the
# uninterrupted run; bad arguments exit 2, bad input 1. Usage: train_resume.sh RMORPH WORKDIR [quick]
# "quick" (the sanitizer build, 10–50 times slower): the same checks on 5 scans of 700–900 vertices
# instead of 8 of 1,500–2,000 (303 s of a sanitized run before).
set -u
rmorph=$1 work=$2 quick=${3:-}
count=8 vertices=1500:2000
[ "$quick" = quick ] && count=5 vertices=700:900
rm -rf "$work" && mkdir -p "$work"
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }

"$rmorph" synth --out "$work/data" --count "$count" --seed 3 --vertices "$vertices" --missing 0.25 --rotate 10 2>/dev/null \
  || { echo "FAIL: synth"; exit 1; }
scans=("$work"/data/scan_*[0-9].ply)
common=(--iterations 2 --reference scan_0000 --threads 2)

"$rmorph" train "${scans[@]}" --out "$work/full.glb" "${common[@]}" --report "$work/full.json" --warped "$work/warped" \
  --truth 2>"$work/full.err" || fail "train exited $?: $(tail -3 "$work/full.err")"
[ -s "$work/full.glb" ] || fail "no model written"
"$rmorph" info "$work/full.glb" --json | grep -q '"df_shape"' || fail "info --json lacks df_shape"
grep -q '"mean_error_mm"' "$work/full.json" || fail "report lacks mean_error_mm"
grep -q '"sigma2_source": "cv"' "$work/full.json" || fail "report's last iteration lacks the CV sigma2"
n=$(ls "$work"/warped/scan_*.ply 2>/dev/null | wc -l)
[ "$n" = "$count" ] || fail "expected $count warped examples, got $n"
grep -aq "property uchar valid" "$work/warped/scan_0003.ply" || fail "warped example lacks the valid property"
# The model carries its training examples' names and coefficients for the page's review.
grep -aq '"training":{"alpha":' "$work/full.glb" || fail "the model carries no training coefficients"
grep -aq '"names":\["scan_0000.ply"' "$work/full.glb" || fail "the training names are not the scan file names"
# The review's saved list (one file name per line) is what --accept reads.
printf 'scan_0001.ply\nscan_0002.ply\n' >"$work/accepted.txt"
"$rmorph" train "${scans[@]}" --out "$work/acc.glb" --iterations 1 --reference scan_0000 --accept "$work/accepted.txt" \
  --report "$work/acc.json" 2>"$work/acc.err" || fail "train --accept FILE exited $?: $(tail -3 "$work/acc.err")"

# --reference as a path to one of the scans (issue 17 item 7: it was read as a list file and refused),
# absolute and in another spelling (relative, through "./" and ".."); the report names the scan chosen.
"$rmorph" train "${scans[@]}" --out "$work/refpath.glb" --iterations 1 --reference "${scans[2]}" \
  --report "$work/refpath.json" 2>"$work/refpath.err" || fail "--reference PATH exited $?: $(tail -3 "$work/refpath.err")"
grep -q '"reference": "[^"]*scan_0002.ply"' "$work/refpath.json" || fail "--reference PATH chose another scan"
(cd "$work/data" && "$rmorph" train "${scans[@]}" --out "$work/refrel.glb" --iterations 1 \
  --reference "./../data/scan_0003.ply" --report "$work/refrel.json" 2>"$work/refrel.err") \
  || fail "--reference ./../data/scan_0003.ply exited $?: $(tail -3 "$work/refrel.err")"
grep -q '"reference": "[^"]*scan_0003.ply"' "$work/refrel.json" || fail "--reference RELATIVE chose another scan"
"$rmorph" train "${scans[@]}" --out "$work/x.glb" --reference "$work/data/reference.ply" 2>/dev/null
[ $? = 2 ] || fail "--reference naming a file that is not one of the scans should exit 2"

# Killed during iteration 2 (the checkpoint of iteration 1 exists), then resumed.
"$rmorph" train "${scans[@]}" --out "$work/killed.glb" "${common[@]}" 2>"$work/killed.err" &
pid=$!
# Polled until the checkpoint appears or the run ends, however slow the build (sanitizers): the run
# always ends (finished or failed), so the wait needs no bound of its own.
while [ ! -s "$work/killed.glb.ckpt" ] && kill -0 $pid 2>/dev/null; do sleep 0.05; done
kill -9 $pid 2>/dev/null
wait $pid 2>/dev/null
[ -s "$work/killed.glb.ckpt" ] || fail "no checkpoint after iteration 1"
[ -e "$work/killed.glb" ] && fail "the killed run wrote a model (it was killed too late to test resuming)"
"$rmorph" train "${scans[@]}" --out "$work/killed.glb" "${common[@]}" --resume 2>"$work/resume.err" \
  || fail "resume exited $?: $(tail -3 "$work/resume.err")"
grep -q "resuming" "$work/resume.err" || fail "resume did not say it resumed"
cmp -s "$work/full.glb" "$work/killed.glb" || fail "the resumed model differs from the uninterrupted one"

# Bad arguments (2) and bad input (1).
"$rmorph" train "${scans[@]}" --out "$work/x.glb" --reference nope 2>/dev/null; [ $? = 2 ] || fail "--reference nope should exit 2"
"$rmorph" train "${scans[@]}" --out "$work/x.glb" --reject scan_9999 2>/dev/null; [ $? = 2 ] || fail "--reject of no scan should exit 2"
"$rmorph" train "${scans[@]}" --out "$work/x.glb" --method closest-mean 2>"$work/m.err"; [ $? = 2 ] || fail "--method closest-mean should exit 2"
grep -q "\-\-method must be fit-only, fit+flow or fit+refine" "$work/m.err" || fail "--method: $(head -1 "$work/m.err")"
"$rmorph" train "${scans[@]}" --out "$work/x.glb" --first-method fit-only 2>"$work/fm.err"; [ $? = 2 ] || fail "--first-method fit-only should exit 2"
grep -q "first-method must be closest-mean, reference-flow or fit+refine" "$work/fm.err" || fail "--first-method: $(head -1 "$work/fm.err")"
"$rmorph" train "${scans[0]}" --out "$work/x.glb" 2>"$work/one.err"; [ $? = 1 ] || fail "one scan should exit 1"
grep -q "at least 2 scans" "$work/one.err" || fail "one scan: $(cat "$work/one.err")"
printf 'garbage' >"$work/bad.ckpt"
"$rmorph" train "${scans[@]}" --out "$work/x.glb" --checkpoint "$work/bad.ckpt" --resume 2>"$work/ck.err"
[ $? = 1 ] || fail "a bad checkpoint should exit 1"
grep -q "bad.ckpt: not an rmorph learning checkpoint" "$work/ck.err" || fail "bad checkpoint: $(cat "$work/ck.err")"

[ $failures = 0 ] && echo "train: all checks passed"
exit $((failures > 0))
