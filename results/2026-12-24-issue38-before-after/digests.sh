#!/usr/bin/env bash
# Prints what the before/after comparison compares, for the runs of `run.sh` in OUT:
#   digests.sh OUT
# every metrics.csv without its time/ rows; every file of every checkpoint and artifact
# folder by its SHA-256, except the measured times in them: trainer_state.json without its
# `wall_seconds` line and the lengths of metrics.csv and the events file (their time/ rows
# have as many digits as the timing needs), SHA256SUMS without the line of trainer_state.json, and the files that
# hold only timings and status (summary.json, the TensorBoard events, artifact.toml, locks).
set -euo pipefail
cd "$1"
for m in $(find runs* artifacts -name metrics.csv | sort); do
  echo "$(grep -v ',time/' "$m" | sha256sum | cut -d' ' -f1)  $m (without time/ rows)"
done
find runs* artifacts -type f \( -path '*/checkpoint/*' -o -path '*/resume/*' -o -path 'artifacts/*' \) \
  ! -name '*.lock' ! -name 'metrics.csv' ! -name 'summary.json' ! -name 'events.out.*' \
  ! -name 'artifact.toml' -print0 | sort -z | while IFS= read -r -d '' f; do
  case "$f" in
    */trainer_state.json) echo "$(grep -vE '"(wall_seconds|metrics_bytes|events_bytes)"' "$f" | sha256sum | cut -d' ' -f1)  $f (without wall_seconds and the metrics files' lengths, which the time/ rows set)" ;;
    */SHA256SUMS) echo "$(grep -v 'trainer_state.json' "$f" | sha256sum | cut -d' ' -f1)  $f (without trainer_state.json)" ;;
    *) sha256sum "$f" ;;
  esac
done
