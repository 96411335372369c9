#!/usr/bin/env bash
# The long fuzz run: the CSV reader and the receive-side payload validation on
# 10^6 generated inputs per property (CI runs 2000). proptest shrinks any failure to a
# minimal input and prints it.
# Usage: bench/fuzz.sh [cases]   (default 1000000)
set -euo pipefail
cd "$(dirname "$0")/.."
export MARGBUS_FUZZ_CASES="${1:-1000000}"
echo "fuzz: $MARGBUS_FUZZ_CASES cases per property"
time cargo test --release -q -p margbus-publisher --test csv_reader fuzz_
time cargo test --release -q -p margbus-msg --test validation fuzz_
