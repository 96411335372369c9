#!/usr/bin/env bash
# The filter core on an emulated Cortex-M4F: builds bench/cortex-m4 for
# thumbv7em-none-eabihf (Debian's rustc with -Zbuild-std=core, linked by lld), runs it on
# qemu's mps2-an386 with semihosting and -icount shift=0 (one instruction per virtual ns),
# checks the golden AFCF vectors in f32 and f64 and afcf-plus and the EKF across the two
# (qemu's exit status), prints the instructions per update of AFCF, afcf-plus and the EKF in
# each precision, then traces the `mix` build instruction by instruction and turns the mix
# into cycles (cycles.py: the M4's documented cycle counts; it fails when afcf-plus in f32 at
# 2 kHz is over its target of 5 200 cycles), and prints the code size of an
# image with each filter in each precision alone.
# Needs deploy/cross.sh setup (run by it if the toolchain is missing).
# Usage: bench/cortex-m4/run.sh [--no-sizes]
set -euo pipefail
cd "$(dirname "$0")"
command -v qemu-system-arm >/dev/null && command -v ld.lld-22 >/dev/null \
    && rustup toolchain list | grep -q '^debian' || ../../deploy/cross.sh setup
export RUSTC_BOOTSTRAP=1 CARGO_TARGET_DIR=../../target/cross
T=thumbv7em-none-eabihf
build() { cargo +debian build -q --release --target $T -Zbuild-std=core "$@"; }
img=$CARGO_TARGET_DIR/$T/release/margbus-cortex-m4
qemu() { timeout 900 qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic \
    -semihosting-config enable=on,target=native -icount shift=0 "$@"; }
size_of() { /usr/lib/llvm-22/bin/llvm-size -A "$1" | awk '$1==".text"{t=$2} $1==".rodata"{r=$2} END{print t, r}'; }

build
out=$(qemu -kernel "$img" 2>&1 | tr -d "\r") || {
    echo "$out"; echo "cortex-m4: the golden run FAILED" >&2; exit 1; }
echo "$out"
cal=$(sed -n 's/^calibration: 200000 instructions = \([0-9]*\) SysTick ticks$/\1/p' <<<"$out")
echo
echo "| filter | precision | dt s | instructions per update (-icount) |"
echo "|---|---|---:|---:|"
sed -n 's|^\([a-z-]*\)/\(f[0-9]*\): \([0-9]*\) SysTick ticks for \([0-9]*\) updates at dt \([0-9.]*\) s$|\1 \2 \3 \4 \5|p' <<<"$out" |
    while read -r f p t n dt; do
        echo "| $f | $p | $dt | $(( t * 200000 / cal / n )) |"
    done

# the cycle estimate: the mix build traced one instruction at a time (-singlestep, every
# executed instruction logged with its address, into a pipe), 40 updates per loop
echo
# (built where the others are: a feature of this crate alone, so core is not built again)
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
build --features mix
cp "$img" "$dir/mix"
mkfifo "$dir/trace"
(qemu -singlestep -d exec,nochain -D "$dir/trace" -kernel "$dir/mix" 2>&1 \
    | tr -d "\r" > "$dir/out") &
python3 cycles.py "$dir/mix" "$dir/trace" "$dir/out"
wait

if [ "${1:-}" = --no-sizes ]; then build; exit 0; fi  # the full image left in place
echo
echo "| image | .text bytes | .rodata bytes (301 golden rows: 31 304) |"
echo "|---|---:|---:|"
for feat in "" afcf,f32 afcf,f64 plus,f32 plus,f64 ekf,f32 ekf,f64; do
    build --no-default-features ${feat:+--features $feat}
    read -r text ro < <(size_of "$img")
    echo "| ${feat:-neither filter} | $text | $ro |"
done
build  # leave the full image in place
