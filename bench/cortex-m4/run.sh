#!/usr/bin/env bash
# The filter core on an emulated Cortex-M4F: builds bench/cortex-m4 for
# thumbv7em-none-eabihf (Debian's rustc with -Zbuild-std=core, linked by lld), runs it on
# qemu's mps2-an386 with semihosting and -icount shift=0 (one instruction per virtual ns),
# checks the golden AFCF vectors (qemu's exit status), and prints the instructions per update
# and the code size of an image with AFCF, with afcf-plus, and with neither.
# Needs deploy/cross.sh setup (run by it if the toolchain is missing).
set -euo pipefail
cd "$(dirname "$0")"
command -v qemu-system-arm >/dev/null && command -v ld.lld-22 >/dev/null \
    && rustup toolchain list | grep -q '^debian' || ../../deploy/cross.sh setup
export RUSTC_BOOTSTRAP=1 CARGO_TARGET_DIR=../../target/cross
T=thumbv7em-none-eabihf
build() { cargo +debian build -q --release --target $T -Zbuild-std=core "$@"; }
img=$CARGO_TARGET_DIR/$T/release/margbus-cortex-m4
size_of() { /usr/lib/llvm-22/bin/llvm-size -A "$img" | awk '$1==".text"{t=$2} $1==".rodata"{r=$2} END{print t, r}'; }

build
out=$(timeout 300 qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic \
    -semihosting-config enable=on,target=native -icount shift=0 -kernel "$img" 2>&1 | tr -d "\r") || {
    echo "$out"; echo "cortex-m4: the golden run FAILED" >&2; exit 1; }
echo "$out"
cal=$(sed -n 's/^calibration: 200000 instructions = \([0-9]*\) SysTick ticks$/\1/p' <<<"$out")
echo
echo "| filter | dt s | instructions per update |"
echo "|---|---:|---:|"
sed -n 's/^\([a-z-]*\): \([0-9]*\) SysTick ticks for 256 updates at dt \([0-9.]*\) s$/\1 \2 \3/p' <<<"$out" |
    while read -r f t dt; do
        echo "| $f | $dt | $(( t * 200000 / cal / 256 )) |"
    done
echo
echo "| image | .text bytes | .rodata bytes (301 golden rows: 31 304) |"
echo "|---|---:|---:|"
for feat in "" afcf plus; do
    build --no-default-features ${feat:+--features $feat}
    read -r text ro < <(size_of)
    echo "| ${feat:-neither filter} | $text | $ro |"
done
build  # leave the full image in place
