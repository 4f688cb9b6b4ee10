#!/usr/bin/env bash
# Runs every cargo fuzz target (fuzz/) for SECONDS seconds each (default 30)
# from the committed seed corpus and regressions; fails on any crash, oracle violation,
# timeout or memory blow-up. `bash .ci/fuzz.sh 600` is the long run whose
# figures the README reports. Installs cargo-fuzz (crates.io) if missing;
# cargo fuzz needs nightly flags, which RUSTC_BOOTSTRAP=1 allows on stable.
set -euo pipefail
cd "$(dirname "$0")/.."
source .ci/setup.sh
seconds="${1:-30}"
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "semmap fuzz: installing cargo-fuzz 0.13.2" >&2
  cargo install cargo-fuzz --version 0.13.2 --locked --quiet
fi
export RUSTC_BOOTSTRAP=1
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
if ! (cd fuzz && cargo fuzz build) >"$work/build.log" 2>&1; then
  cat "$work/build.log" >&2
  exit 1
fi
bin="$CARGO_TARGET_DIR/x86_64-unknown-linux-gnu/release"
# Dictionaries of the tokens that nest or chain (brackets, UNION, @context,
# ...), so the fuzzer reaches deep documents and queries quickly.
declare -A dict=([ontology_load]=ontology_load [sparql_gate]=sparql [request_conversion]=sparql)
for target in ontology_load sparql_gate request_conversion; do
  mkdir -p "$work/$target" "$work/artifacts/$target"
  cp fuzz/corpus/"$target"/* "$work/$target/"
  if [ -d fuzz/regressions/"$target" ]; then cp fuzz/regressions/"$target"/* "$work/$target/"; fi
  if ! "$bin/$target" "$work/$target" -max_total_time="$seconds" -timeout=30 -rss_limit_mb=4096 -dict="fuzz/dictionaries/${dict[$target]}.dict" \
      -artifact_prefix="$work/artifacts/$target/" -print_final_stats=1 >"$work/$target.log" 2>&1; then
    tail -40 "$work/$target.log" >&2
    for f in "$work/artifacts/$target"/*; do
      [ -f "$f" ] && { echo "failing input $f:" >&2; od -c "$f" | head -20 >&2; }
    done
    echo "semmap fuzz: $target failed; add the input to fuzz/regressions/$target/ once fixed" >&2
    exit 1
  fi
  runs=$(grep -m1 'stat::number_of_executed_units' "$work/$target.log" | awk '{print $2}')
  rss=$(grep -m1 'stat::peak_rss_mb' "$work/$target.log" | awk '{print $2}')
  echo "fuzz $target: ${runs} runs in ${seconds} s, no failure, peak RSS ${rss} MB"
done
