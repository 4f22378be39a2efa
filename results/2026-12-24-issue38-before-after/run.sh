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
"$here/digests.sh" "$out" > digests.txt
