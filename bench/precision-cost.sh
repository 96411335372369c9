#!/usr/bin/env bash
# Instructions per update of AFCF, afcf-plus and the EKF in f64 and in f32, on x86-64
# (callgrind) and aarch64 (qemu-user's execution log, one line per instruction with
# -singlestep), from the `cost` example of margbus-filters: two runs, N and 2N updates,
# cancel the start-up. Needs valgrind, and deploy/cross.sh setup for aarch64 (run by it).
# Usage: bench/precision-cost.sh [--no-aarch64]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p margbus-filters --example cost
host=target/release/examples/cost
arm=""
if [ "${1:-}" != "--no-aarch64" ]; then
    bash deploy/cross.sh aarch64 build -q -p margbus-filters --example cost
    arm=target/cross/aarch64-unknown-linux-gnu/release/examples/cost
fi
callgrind() {
    valgrind --tool=callgrind --callgrind-out-file=/dev/null "$host" "$@" 2>&1 \
        | sed -n 's/.*Collected : \([0-9]*\).*/\1/p'
}
qemu_count() {
    local fifo
    fifo=$(mktemp -u) && mkfifo "$fifo"
    QEMU_LD_PREFIX=/ qemu-aarch64-static -singlestep -d exec,nochain -D "$fifo" "$arm" "$@" >/dev/null &
    grep -c '^Trace' "$fifo"
    wait
    rm -f "$fifo"
}
printf '| filter | precision | x86-64 instructions per update | aarch64 instructions per update |\n'
printf '|---|---|---:|---:|\n'
for f in afcf afcf-plus ekf; do
    n=20000; m=2000; [ "$f" = ekf ] && m=500
    for p in f64 f32; do
        a=$(callgrind "$f" "$p" $n); b=$(callgrind "$f" "$p" $((2 * n)))
        x86=$(( (b - a) / n ))
        aa="n/a"
        if [ -n "$arm" ]; then
            a=$(qemu_count "$f" "$p" $m); b=$(qemu_count "$f" "$p" $((2 * m)))
            aa=$(( (b - a) / m ))
        fi
        printf '| %s | %s | %d | %s |\n' "$f" "$p" "$x86" "$aa"
    done
done
