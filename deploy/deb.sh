#!/usr/bin/env bash
# A Debian package of margbus for amd64 or arm64, with dpkg-deb (no other tool):
#
#   deploy/deb.sh amd64 [OUT_DIR]   # from target/release/margbus
#   deploy/deb.sh arm64 [OUT_DIR]   # from target/cross/aarch64-unknown-linux-gnu/release/margbus
#                                   # (deploy/cross.sh aarch64 build -p margbus first)
#
# Contents: /usr/bin/margbus (it runs every process: `margbus ingest …`), the systemd units
# and the IMU drop-in from deploy/systemd (run as the `margbus` system user, which postinst
# creates), the configurations from deploy/config as conffiles under /etc/margbus/, and the
# udev rule for IIO devices. Prints the path of the .deb.
set -euo pipefail
cd "$(dirname "$0")/.."
arch=${1:?usage: deploy/deb.sh amd64|arm64 [OUT_DIR]}
out=${2:-target/deb}
case "$arch" in
    amd64) bin=${MARGBUS_BIN:-target/release/margbus}; strip=strip ;;
    arm64) bin=${MARGBUS_BIN:-target/cross/aarch64-unknown-linux-gnu/release/margbus}
        strip=aarch64-linux-gnu-strip ;;
    *) echo "deb.sh: arch must be amd64 or arm64" >&2; exit 2 ;;
esac
[ -x "$bin" ] || { echo "deb.sh: $bin is not built" >&2; exit 2; }
version=$(sed -n 's/^version = "\(.*\)"/\1/p' launcher/Cargo.toml | head -1)
root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
chmod 0755 "$root"
install -D -m 0755 "$bin" "$root/usr/bin/margbus"
"$strip" --strip-debug "$root/usr/bin/margbus"
install -d "$root/etc/margbus" "$root/lib/systemd/system/margbus-ingest.service.d" \
    "$root/lib/udev/rules.d" "$root/DEBIAN" "$root/usr/share/doc/margbus"
install -m 0644 deploy/config/*.toml "$root/etc/margbus/"
# the units call the one binary: /usr/local/bin/margbus-X → /usr/bin/margbus X
for u in deploy/systemd/*.service deploy/systemd/*.target; do
    sed 's|/usr/local/bin/margbus-\([a-z]*\)|/usr/bin/margbus \1|' "$u" \
        > "$root/lib/systemd/system/$(basename "$u")"
done
# the IMU drop-in is shipped beside the unit, disabled (.example): enable by copying it to
# /etc/systemd/system/margbus-ingest.service.d/iio.conf
sed 's|/usr/local/bin/margbus-\([a-z]*\)|/usr/bin/margbus \1|' \
    deploy/systemd/margbus-ingest.service.d/iio.conf \
    > "$root/usr/share/doc/margbus/margbus-ingest-iio.conf.example"
rmdir "$root/lib/systemd/system/margbus-ingest.service.d"
install -m 0644 deploy/udev/90-margbus-iio.rules "$root/lib/udev/rules.d/"
install -m 0644 deploy/dt/icm42688-spi0-overlay.dts "$root/usr/share/doc/margbus/"
(cd "$root" && find etc -type f | sed 's|^|/|' | sort) > "$root/DEBIAN/conffiles"
size=$(du -sk "$root/usr" "$root/etc" "$root/lib" | awk '{s+=$1} END {print s}')
cat > "$root/DEBIAN/control" <<CONTROL
Package: margbus
Version: $version
Architecture: $arch
Maintainer: margbus developers <margbus@example.invalid>
Installed-Size: $size
Depends: libc6, adduser
Section: misc
Priority: optional
Description: real-time attitude service over shared memory
 An ingest (simulator, CSV replay, Linux IIO IMUs), estimators (afcf-plus, AFCF, EKF) and
 consumers (logger, controller) as separate processes over iceoryx2 shared memory.
CONTROL
cat > "$root/DEBIAN/postinst" <<'POSTINST'
#!/bin/sh
set -e
if [ "$1" = configure ]; then
    if ! getent passwd margbus >/dev/null; then
        adduser --system --group --home /var/lib/margbus --no-create-home margbus >/dev/null
    fi
    install -d -o margbus -g margbus /var/lib/margbus
    if [ -d /run/systemd/system ]; then systemctl daemon-reload || true; fi
    if command -v udevadm >/dev/null; then udevadm control --reload || true; fi
fi
POSTINST
chmod 0755 "$root/DEBIAN/postinst"
mkdir -p "$out"
deb="$out/margbus_${version}_${arch}.deb"
dpkg-deb --root-owner-group -Zxz --build "$root" "$deb" >/dev/null
echo "$deb"
