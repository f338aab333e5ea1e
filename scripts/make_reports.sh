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
# repository root or anywhere: paths are resolved against this script's repository.
# reports/calibration/ is written by `tamerbench calibrate` and reports/trainer-population*
# by their own study files; neither is regenerated here.
set -u
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
root="$(cd "${1:-$repo/results}" 2>/dev/null && pwd)" || { echo "make_reports: no results root ${1:-results/}" >&2; exit 2; }
cd "$repo" || exit 2

studies=(
  paper-seq-mc paper-seq-cp paper-sim-mc paper-sim-cp
  paper-seq-cp-expert paper-sim-mc-h2 paper-sim-mc-h2-30 paper-sim-cp-expert paper-sim-cp-expert-30
  original-sim-mc sim-cp-cause-ab sim-cp-cause-cs
)
for f in studies/robustness-*.toml; do studies+=("$(basename "$f" .toml)"); done

skipped=()
report() {  # report OUT FOLDER...: one (combined when several) report, timed
  local out=$1; shift
  local f
  for f in "$@"; do
    [[ -d $f ]] || { skipped+=("$out (no $f)"); return; }
  done
  local t0=$SECONDS
  if tamerbench report "$@" --out "$out" > /dev/null; then
    echo "$out: $((SECONDS - t0)) s"
  else
    skipped+=("$out (tamerbench report failed)")
  fi
}

# the per-study reports from one process (tamerbench report --each): one import, one load each
present=()
for s in "${studies[@]}"; do
  if [[ -d $root/$s ]]; then present+=("$root/$s"); else skipped+=("reports/$s (no $root/$s)"); fi
done
if ((${#present[@]})); then
  t0=$SECONDS
  if tamerbench report "${present[@]}" --each --out reports > /dev/null; then
    echo "${#present[@]} study reports (--each): $((SECONDS - t0)) s"
  else
    skipped+=("the study reports (tamerbench report --each failed)")
  fi
fi
report reports/paper "$root/paper-seq-mc" "$root/paper-seq-cp" "$root/paper-sim-mc" "$root/paper-sim-cp"
report reports/paper-calibrated "$root/paper-seq-mc" "$root/paper-seq-cp-expert" \
  "$root/paper-sim-mc-h2-30" "$root/paper-sim-cp-expert-30"

if ((${#skipped[@]})); then
  printf 'skipped: %s\n' "${skipped[@]}" >&2
  exit 1
fi
