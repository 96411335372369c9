#!/usr/bin/env bash
# The packages installed the way an operator installs them: a Debian bookworm root made by
# debootstrap, booted with systemd as init under qemu-system-x86_64 (pure emulation, the
# kernel of tests/kernel/run.sh), where tests/system/guest.sh installs the .debs with apt,
# starts margbus.target, stops it and purges the packages.
#
#   tests/system/run.sh setup           # the kernel, debootstrap's root (cached in target/system)
#   tests/system/run.sh boot OUT DEB…   # a fresh disk from that root; the guest runs
#                                       # tests/system/guest.sh with DEB… and leaves its
#                                       # findings in OUT; exit code: the guest script's
#
# The disk is an ext4 image made from the cached root at every boot (mkfs.ext4 -d), so each
# run starts from the same untouched system. The guest sees this tree read-only over 9p at
# /host (the .debs and the script) and OUT writable at /out. qemu is ended on any exit.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
. tests/kernel/qemu.sh
KCACHE=$ROOT/target/kernel
CACHE=$ROOT/target/system
SUITE=bookworm
MIRROR=${SYSTEM_MIRROR:-http://deb.debian.org/debian}
# what an operator's minimal flight computer has besides debootstrap's minbase: systemd as
# init, udev, adduser (the package's postinst), man-db and bash-completion (the manual and
# the completions are checked after install)
INCLUDE=systemd-sysv,udev,adduser,man-db,bash-completion,procps

setup() {
    bash tests/kernel/run.sh setup
    need system debootstrap e2fsprogs
    mkdir -p "$CACHE"
    if [ ! -f "$CACHE/rootfs.tar" ]; then
        local r=$CACHE/rootfs
        rm -rf "$r"
        echo "system: debootstrap $SUITE (minbase + $INCLUDE) from $MIRROR" >&2
        debootstrap --variant=minbase --include="$INCLUDE" "$SUITE" "$r" "$MIRROR" \
            > "$CACHE/debootstrap.log" 2>&1 \
            || { tail -20 "$CACHE/debootstrap.log" >&2; exit 1; }
        configure "$r"
        tar -C "$r" --numeric-owner -cf "$CACHE/rootfs.tar.part" .
        mv "$CACHE/rootfs.tar.part" "$CACHE/rootfs.tar"
        rm -rf "$r"
    fi
    initramfs
}

# the guest's own settings: the shares, a console, the unit that runs the test, and nothing
# that waits for a network it does not have
configure() {
    local r=$1
    echo margbus-guest > "$r/etc/hostname"
    cat > "$r/etc/fstab" <<'FSTAB'
/dev/vda / ext4 defaults 0 1
host /host 9p trans=virtio,version=9p2000.L,msize=512000,ro,nofail 0 0
out /out 9p trans=virtio,version=9p2000.L,msize=512000,nofail 0 0
FSTAB
    mkdir -p "$r/host" "$r/out"
    cat > "$r/etc/systemd/system/install-test.service" <<'UNIT'
[Unit]
Description=margbus install test (tests/system/guest.sh)
Requires=host.mount out.mount
After=host.mount out.mount systemd-udev-settle.service multi-user.target

[Service]
Type=oneshot
EnvironmentFile=/out/guest.env
ExecStart=/bin/sh -c 'cd "$GUEST_CWD" && bash tests/system/guest.sh $GUEST_DEBS > /out/guest.log 2>&1; echo $? > /out/guest.rc; sync'
ExecStartPost=/bin/systemctl --no-block poweroff
StandardOutput=journal+console

[Install]
WantedBy=default.target
UNIT
    ln -sf /etc/systemd/system/install-test.service \
        "$r/etc/systemd/system/multi-user.target.wants/install-test.service"
    # nothing in the guest for these to do
    for u in systemd-timesyncd apt-daily.timer apt-daily-upgrade.timer e2scrub_all.timer \
        man-db.timer fstrim.timer; do
        ln -sf /dev/null "$r/etc/systemd/system/$u"
    done
    ln -sf /dev/null "$r/etc/systemd/system/man-db.service"
}

# busybox, the modules the kernel needs to reach its disk and the shares, and an init that
# mounts the disk and hands over to systemd
initramfs() {
    local kv ird=$CACHE/initramfs kroot=$KCACHE/root f
    kv=$(cat "$KCACHE/version")
    rm -rf "$ird" && mkdir -p "$ird"/{bin,dev,proc,sys,newroot,mods}
    cp /bin/busybox "$ird/bin/busybox"
    for f in $(for m in virtio_pci virtio_blk ext4 9pnet_virtio 9p crc32c_generic; do
                   modprobe -d "$kroot" -S "$kv" --show-depends "$m" | awk '$1 == "insmod" {print $2}'
               done | awk '!seen[$0]++'); do
        cp "$f" "$ird/mods/"
        basename "$f" .ko >> "$ird/mods/order"
    done
    cat > "$ird/init" <<'INIT'
#!/bin/busybox sh
/bin/busybox --install -s /bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
for m in $(cat /mods/order); do insmod "/mods/$m.ko" 2>/dev/null; done
mount -t ext4 /dev/vda /newroot || { echo "init: no root disk"; poweroff -f; }
umount /proc /sys
mount --move /dev /newroot/dev
exec switch_root /newroot /lib/systemd/systemd
INIT
    chmod +x "$ird/init"
    (cd "$ird" && find . | cpio -o -H newc --quiet | gzip -1) > "$CACHE/initramfs.gz"
}

boot() {
    local out kv
    out=$(guest_out system "$1") || return 2
    shift
    kv=$(cat "$KCACHE/version")
    local debs=() d
    for d in "$@"; do debs+=("/host$(cd "$(dirname "$d")" && pwd)/$(basename "$d")"); done
    {
        echo "GUEST_CWD=/host$ROOT"
        echo "GUEST_DEBS=${debs[*]}"
        env | grep '^SYSTEM_' || true
    } > "$out/guest.env"
    local disk=$CACHE/disk.img work=$CACHE/disk-root
    rm -rf "$work" "$disk" && mkdir -p "$work"
    tar -C "$work" --numeric-owner -xf "$CACHE/rootfs.tar"
    mkfs.ext4 -q -F -L margbus-root -d "$work" "$disk" 3G > /dev/null
    rm -rf "$work"
    local rc=0
    guest system "$out" "${SYSTEM_TIMEOUT_S:-900}" "$KCACHE/root/boot/vmlinuz-$kv" \
        "$CACHE/initramfs.gz" "console=ttyS0 panic=-1 quiet loglevel=4 systemd.show_status=0 rw" \
        -drive file="$disk",format=raw,if=virtio,cache=unsafe || rc=$?
    rm -f "$disk"
    return $rc
}

case "${1:-}" in
    setup) setup ;;
    boot) shift; [ $# -ge 2 ] || { echo "usage: $0 boot OUT DEB…" >&2; exit 2; }; boot "$@" ;;
    *) echo "usage: $0 setup | boot OUT DEB…" >&2; exit 2 ;;
esac
