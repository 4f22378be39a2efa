#!/usr/bin/env bash
# Runs the before/after specs with one deer binary into one folder:
#   run.sh BINARY OUT
# the default demo (`deer run`), then each spec of specs/ with its own artifact store, and a
# copy of every run folder's metrics.csv (time rows left out) and checkpoint files' digests.
set -euo pipefail
bin=$(realpath "$1"); out=$(realpath -m "$2"); here=$(dirname "$(realpath "$0")")
mkdir -p "$out"
cd "$out"
export DEER_ARTIFACTS="$out/artifacts"
"$bin" run --quiet --threads 2 --runs-dir "$out/runs" > demo.log 2>&1
for spec in "$here"/specs/*.toml; do
  name=$(basename "$spec" .toml)
  "$bin" run --quiet --threads 2 --runs-dir "$out/runs-$name" "$spec" > "$name.log" 2>&1
done
# What is compared: metrics without the time/ rows, and every file of every checkpoint and
# artifact folder by its SHA-256 (paths relative to $out).
: > digests.txt
for m in $(find runs* artifacts -name metrics.csv | sort); do
  echo "$(grep -v ',time/' "$m" | sha256sum | cut -d' ' -f1)  $m (without time/ rows)" >> digests.txt
done
find runs* artifacts -type f \( -path '*/checkpoint/*' -o -path '*/resume/*' -o -path 'artifacts/*' \) \
  ! -name '*.lock' ! -name 'metrics.csv' ! -name 'summary.json' ! -name 'events.out.*' ! -name 'artifact.toml' \
  -print0 | sort -z | xargs -0 sha256sum >> digests.txt
