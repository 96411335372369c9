#!/usr/bin/env bash
# Instructions per update of each filter, counted by callgrind (stable on a noisy VM: it
# counts instructions, not time). Two runs per filter (N and 2N updates) cancel start-up
# (reading the CSV, building the filter): per update = (Ir(2N) - Ir(N)) / N.
# Usage: bench/callgrind.sh [filters...]   (needs valgrind; builds margbus-bench in release)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p margbus-bench --bin margbus-bench
bin=target/release/margbus-bench
filters=("$@")
[ ${#filters[@]} -gt 0 ] || filters=(afcf fcf ekf afcf-plus madgwick mahony fusion vqf)
n=20000
ir() {
  valgrind --tool=callgrind --callgrind-out-file=/dev/null "$bin" loop --filter "$1" --updates "$2" 2>&1 \
    | sed -n 's/.*Collected : \([0-9]*\).*/\1/p'
}
printf '| filter | instructions/update |\n|---|---:|\n'
for f in "${filters[@]}"; do
  a=$(ir "$f" $n); b=$(ir "$f" $((2 * n)))
  printf '| %s | %d |\n' "$f" $(( (b - a) / n ))
done
