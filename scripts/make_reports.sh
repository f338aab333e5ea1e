#!/usr/bin/env bash
# Regenerate every committed report under reports/ from a results root.
#
#   scripts/make_reports.sh                 # results root results/ (tamerbench run's default --out)
#   scripts/make_reports.sh /data/results   # another root: <root>/<study> per study
#
# One report per study whose results folder <root>/<study> exists (reports/<study>/), then the
# combined reports: reports/paper/ (the four paper studies, with the "Paper findings"
# section) and reports/paper-calibrated/ (the same findings with the calibrated-trainer
# companions in place of the typical-trainer studies). A study whose folder is missing is
# listed as skipped and its report is left as it is; the exit status is then 1. Run from the
# repository root or anywhere: paths are resolved against this script's repository. The
# reports are made from inside the results root, given the study names (not paths), so a
# report's warnings name the study ("paper-seq-mc: ...") and never this machine's paths.
# reports/calibration/ is written by `tamerbench calibrate` and reports/trainer-population*
# by their own study files; neither is regenerated here.
set -u
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
root="$(cd "${1:-$repo/results}" 2>/dev/null && pwd)" || { echo "make_reports: no results root ${1:-results/}" >&2; exit 2; }
cd "$root" || exit 2  # study folders are named relative to the root from here on
reports="$repo/reports"

studies=(
  paper-seq-mc paper-seq-cp paper-sim-mc paper-sim-cp
  paper-seq-cp-expert paper-seq-cp-quality paper-sim-cp-quality paper-sim-mc-h2 paper-sim-mc-h2-30 paper-sim-cp-expert paper-sim-cp-expert-30
  original-sim-mc sim-cp-cause-ab sim-cp-cause-cs cp-cutoff
)
for f in "$repo"/studies/robustness-*.toml; do studies+=("$(basename "$f" .toml)"); done

skipped=()
report() {  # report NAME STUDY...: one (combined when several) report reports/NAME, timed
  local name=$1; shift
  local s
  for s in "$@"; do
    [[ -d $s ]] || { skipped+=("reports/$name (no $root/$s)"); return; }
  done
  local t0=$SECONDS
  if tamerbench report "$@" --out "$reports/$name" > /dev/null; then
    echo "reports/$name: $((SECONDS - t0)) s"
  else
    skipped+=("reports/$name (tamerbench report failed)")
  fi
}

# the per-study reports from one process (tamerbench report --each): one import, one load each
present=()
for s in "${studies[@]}"; do
  if [[ -d $s ]]; then present+=("$s"); else skipped+=("reports/$s (no $root/$s)"); fi
done
if ((${#present[@]})); then
  t0=$SECONDS
  if tamerbench report "${present[@]}" --each --out "$reports" > /dev/null; then
    echo "${#present[@]} study reports (--each): $((SECONDS - t0)) s"
  else
    skipped+=("the study reports (tamerbench report --each failed)")
  fi
fi
report paper paper-seq-mc paper-seq-cp paper-sim-mc paper-sim-cp
report paper-calibrated paper-seq-mc paper-seq-cp-expert paper-sim-mc-h2-30 paper-sim-cp-expert-30

if ((${#skipped[@]})); then
  printf 'skipped: %s\n' "${skipped[@]}" >&2
  exit 1
fi
