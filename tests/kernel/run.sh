#!/usr/bin/env bash
# The IIO ingest against a real Linux kernel: Debian's kernel under qemu-system-x86_64 (pure
# emulation), its real bmi160 and ak8975 drivers probed on i2c-stub, the hrtimer trigger
# modules that Debian does not build compiled here out of tree.
#
#   tests/kernel/run.sh setup          # install and build what the guest needs (cached)
#   tests/kernel/run.sh boot OUT CMD…  # boot the guest; it runs CMD (a path in this tree) in
#                                      # the host's filesystem, with OUT writable; exit code
#                                      # of CMD
#
# The guest sees the host's / read-only over 9p (so it runs the binaries just built), with
# its own /proc, /sys, /dev, /tmp and /dev/shm, and OUT (a directory of the host's) writable.
# Everything is kept under target/kernel: the kernel package unpacked, the three modules, the
# initramfs. Nothing is installed into the host's kernel; qemu is ended on any exit.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
. tests/kernel/qemu.sh
CACHE=$ROOT/target/kernel

PACKAGES=(qemu-system-x86 busybox-static cpio kmod linux-source-6.1 gcc make)

# the kernel Debian's metapackage points at today (e.g. 6.1.0-59-amd64)
kernel_version() {
    apt-cache depends linux-image-amd64 2>/dev/null \
        | sed -n 's/^ *Depends: linux-image-\([0-9.-]*-amd64\)\(-unsigned\)\?$/\1/p' | head -1
}

setup() {
    local kv
    kv=$(cat "$CACHE/version" 2>/dev/null || true)
    [ -n "$kv" ] || kv=$(kernel_version)
    if [ -z "$kv" ]; then
        apt-get update -qq
        kv=$(kernel_version)
    fi
    [ -n "$kv" ] || { echo "kernel: no linux-image-amd64 in Debian's package lists" >&2; exit 1; }
    need kernel "${PACKAGES[@]}" "linux-headers-$kv"
    mkdir -p "$CACHE"
    local kroot=$CACHE/root mods=$CACHE/root/lib/modules/$kv
    if [ ! -f "$kroot/boot/vmlinuz-$kv" ]; then
        echo "kernel: unpacking linux-image-$kv" >&2
        rm -rf "$kroot" "$CACHE"/*.deb
        (cd "$CACHE" && apt-get download -qq "linux-image-$kv" 2>/dev/null \
            || apt-get download -qq "linux-image-$kv-unsigned")
        dpkg-deb -x "$CACHE"/linux-image-"$kv"*.deb "$kroot"
        rm -f "$CACHE"/*.deb
    fi
    # the software trigger: configfs, sw-trigger and hrtimer, from Debian's source of the
    # same kernel, against its headers
    if [ ! -f "$mods/extra/iio-trig-hrtimer.ko" ]; then
        echo "kernel: building the hrtimer trigger modules" >&2
        local b=$CACHE/modules
        rm -rf "$b" && mkdir -p "$b"
        tar -xJf /usr/src/linux-source-6.1.tar.xz -C "$b" --strip-components=3 \
            linux-source-6.1/drivers/iio/industrialio-configfs.c \
            linux-source-6.1/drivers/iio/industrialio-sw-trigger.c
        tar -xJf /usr/src/linux-source-6.1.tar.xz -C "$b" --strip-components=4 \
            linux-source-6.1/drivers/iio/trigger/iio-trig-hrtimer.c
        echo "obj-m += industrialio-configfs.o industrialio-sw-trigger.o iio-trig-hrtimer.o" \
            > "$b/Kbuild"
        make -s -C "/usr/src/linux-headers-$kv" M="$b" modules 2>&1 \
            | grep -v "Skipping BTF generation" >&2 || true
        mkdir -p "$mods/extra"
        cp "$b"/*.ko "$mods/extra/"
        depmod -b "$kroot" "$kv"
    fi
    # the initramfs: busybox, the 9p modules, and the init that mounts the host
    local ird=$CACHE/initramfs
    rm -rf "$ird" && mkdir -p "$ird"/{bin,dev,proc,sys,host,out,lib/modules,mods}
    cp /bin/busybox "$ird/bin/busybox"
    local f
    for f in $(for m in virtio_pci 9pnet_virtio 9p; do
                   modprobe -d "$kroot" -S "$kv" --show-depends "$m" | awk '{print $2}'
               done | awk '!seen[$0]++'); do
        cp "$f" "$ird/mods/"
        basename "$f" .ko >> "$ird/mods/order"
    done
    cp tests/kernel/init "$ird/init"
    chmod +x "$ird/init"
    (cd "$ird" && find . | cpio -o -H newc --quiet | gzip -1) > "$CACHE/initramfs.gz"
    echo "$kv" > "$CACHE/version"
}

boot() {
    local out kv
    out=$(guest_out kernel "$1") || return 2
    shift
    kv=$(cat "$CACHE/version")
    # what the guest's init runs (paths without spaces: the init splits on them)
    # and the KERNEL_* settings of this environment, passed on
    {
        echo "export GUEST_MODULES=$CACHE/root/lib/modules"
        echo "export GUEST_OUT=$out"
        echo "export GUEST_CWD=$ROOT"
        echo "export GUEST_CMD='$*'"
        env | grep '^KERNEL_' | sed "s/^\([A-Z_0-9]*\)=\(.*\)$/export \1='\2'/" || true
    } > "$out/guest.env"
    guest kernel "$out" "${KERNEL_TIMEOUT_S:-900}" "$CACHE/root/boot/vmlinuz-$kv" \
        "$CACHE/initramfs.gz" "console=ttyS0 panic=-1 quiet loglevel=4"
}

case "${1:-}" in
    setup) setup ;;
    boot) shift; [ $# -ge 2 ] || { echo "usage: $0 boot OUT CMD…" >&2; exit 2; }; boot "$@" ;;
    *) echo "usage: $0 setup | boot OUT CMD…" >&2; exit 2 ;;
esac
