#!/usr/bin/env bash
# Run fuzz targets one after another, SECONDS each (default 600), at low priority; crashes,
# OOMs and timeouts are kept in artifacts/TARGET/ and fuzzing goes on (libFuzzer fork mode).
# Usage: fuzz/run.sh [SECONDS] TARGET...   (targets: image table scene target experiment calib)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
secs=${1:-600}
shift || true
for t in "$@"; do
  mkdir -p "corpus/$t" "artifacts/$t"
  nice -n 10 cargo +nightly fuzz run -O "$t" "corpus/$t" "seeds/$t" -- \
    -max_total_time="$secs" -rss_limit_mb=1024 -malloc_limit_mb=1024 -timeout=10 \
    -fork=1 -ignore_crashes=1 -ignore_ooms=1 -ignore_timeouts=1 \
    -artifact_prefix="artifacts/$t/" 2>&1 | tee "fuzz-$t.log"
done
