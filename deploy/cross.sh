#!/usr/bin/env bash
# Build or test margbus for a flight computer's CPU on this x86-64 machine, with Debian's
# packages only (rustup cannot download targets here):
#
#   deploy/cross.sh aarch64 build      # release binaries: target/cross/aarch64-unknown-linux-gnu/release/
#   deploy/cross.sh aarch64 test [ARGS]  # the test suite under qemu-user (cargo test ARGS)
#   deploy/cross.sh armv7 build|check|test [ARGS]
#   deploy/cross.sh setup              # only install and register what the others need
#
# Installs (as root, once) Debian's rustc-web/cargo-web with the arm64 and armhf standard
# libraries, the cross linkers and qemu-user-static; links that toolchain as `debian` in
# rustup; registers qemu in binfmt_misc so that a test can start another target binary.
# Outputs go to target/cross (armv7: target/cross-armv7) so the two toolchains never rebuild
# each other's artefacts; armv7 has a directory of its own so that its build never waits
# for cargo's lock on the aarch64 one (an aarch64 test run holds it throughout).
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(rustc-web cargo-web qemu-user-static gcc-aarch64-linux-gnu libc6-dev-arm64-cross
    libc6:arm64 libc6:armhf libstd-rust-web-dev:arm64 gcc-arm-linux-gnueabihf libc6-dev-armhf-cross
    libstd-rust-web-dev:armhf rust-web-src lld-22 qemu-system-arm)

setup() {
    local missing=()
    for p in "${PACKAGES[@]}"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" \
            || missing+=("$p")
    done
    if ((${#missing[@]})); then
        echo "cross.sh: installing ${missing[*]}" >&2
        dpkg --add-architecture arm64
        dpkg --add-architecture armhf
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
    fi
    if command -v rustup >/dev/null && ! rustup toolchain list | grep -q '^debian'; then
        rustup toolchain link debian /usr
    fi
    # binfmt_misc: a test binary that starts another target binary (the whole-system tests)
    if [ ! -e /proc/sys/fs/binfmt_misc/register ]; then
        mount -t binfmt_misc binfmt_misc /proc/sys/fs/binfmt_misc
    fi
    for arch in aarch64 arm; do
        if [ ! -e "/proc/sys/fs/binfmt_misc/qemu-$arch" ]; then
            grep -v '^#' "/usr/lib/binfmt.d/qemu-$arch.conf" > /proc/sys/fs/binfmt_misc/register
        fi
    done
    # the binfmt interpreter looks for the target's dynamic loader and libc under
    # /etc/qemu-binfmt/<arch>: the multiarch ones in / (libc6:arm64, libc6:armhf). The cross
    # packages' copy in /usr/<triple> hangs in the first pthread_create under qemu-user.
    mkdir -p /etc/qemu-binfmt
    ln -sfn / /etc/qemu-binfmt/aarch64
    ln -sfn / /etc/qemu-binfmt/arm
}

cargo_debian() {
    if command -v rustup >/dev/null; then cargo +debian "$@"; else /usr/bin/cargo "$@"; fi
}

what=${1:-}
action=${2:-build}
case "$what" in
    setup) setup; exit 0 ;;
    aarch64) triple=aarch64-unknown-linux-gnu dir=target/cross; export QEMU_LD_PREFIX=/ ;;
    armv7) triple=armv7-unknown-linux-gnueabihf dir=target/cross-armv7; export QEMU_LD_PREFIX=/ ;;
    *) echo "usage: deploy/cross.sh aarch64|armv7 build|check|test [cargo args] | setup" >&2; exit 2 ;;
esac
shift 2 || shift $#
setup
export CARGO_TARGET_DIR=$dir
case "$action" in
    build|check) cargo_debian "$action" --release --target "$triple" "$@" ;;
    # under emulation the CPU is the limit: one test thread per core (not .cargo/config.toml's 4)
    test) RUST_TEST_THREADS=${RUST_TEST_THREADS:-$(nproc)} \
        cargo_debian test --release --target "$triple" "$@" ;;
    *) echo "cross.sh: action must be build, check or test" >&2; exit 2 ;;
esac
