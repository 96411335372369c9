#!/usr/bin/env bash
# A Debian package of margbus for amd64 or arm64, with dpkg-deb:
#
#   deploy/deb.sh amd64 [OUT_DIR]   # from target/release/margbus
#   deploy/deb.sh arm64 [OUT_DIR]   # from target/cross/aarch64-unknown-linux-gnu/release/margbus
#                                   # (deploy/cross.sh aarch64 build -p margbus first)
#
# Contents: /usr/bin/margbus (it runs every process: `margbus ingest …`), the systemd units
# and the IMU drop-in from deploy/systemd (run as the `margbus` system user, which postinst
# creates), the configurations from deploy/config as conffiles under /etc/margbus/, and the
# udev rule for IIO devices, the manual pages and shell completions (`margbus generate-docs`,
# from the host's build: they are the same on every architecture), the changelog and the
# DEP-5 copyright of every crate linked in (deploy/copyright.py). The binary is stripped as
# dh_strip does. Prints the path of the .deb.
set -euo pipefail
cd "$(dirname "$0")/.."
arch=${1:?usage: deploy/deb.sh amd64|arm64 [OUT_DIR]}
out=${2:-target/deb}
case "$arch" in
    amd64) bin=${MARGBUS_BIN:-target/release/margbus}; strip=strip
        triple=x86_64-unknown-linux-gnu ;;
    arm64) bin=${MARGBUS_BIN:-target/cross/aarch64-unknown-linux-gnu/release/margbus}
        strip=aarch64-linux-gnu-strip; triple=aarch64-unknown-linux-gnu ;;
    *) echo "deb.sh: arch must be amd64 or arm64" >&2; exit 2 ;;
esac
[ -x "$bin" ] || { echo "deb.sh: $bin is not built" >&2; exit 2; }
# the manual pages come from a binary that runs here: the host's build if there is one (the
# arm64 one runs too, through binfmt_misc)
docs_bin=${MARGBUS_DOCS_BIN:-target/release/margbus}
[ -x "$docs_bin" ] || docs_bin=$bin
version=$(sed -n 's/^version = "\(.*\)"/\1/p' launcher/Cargo.toml | head -1)
root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
chmod 0755 "$root"
umask 022
install -D -m 0755 "$bin" "$root/usr/bin/margbus"
"$strip" --remove-section=.comment --remove-section=.note --strip-unneeded "$root/usr/bin/margbus"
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
# the manual and the completions
gen=$(mktemp -d)
trap 'rm -rf "$root" "$gen"' EXIT
"$docs_bin" generate-docs "$gen" >/dev/null
install -d "$root/usr/share/man/man1" "$root/usr/share/bash-completion/completions" \
    "$root/usr/share/zsh/vendor-completions" "$root/usr/share/fish/vendor_completions.d"
for m in "$gen"/*.1; do gzip -9n < "$m" > "$root/usr/share/man/man1/$(basename "$m").gz"; done
install -m 0644 "$gen/margbus.bash" "$root/usr/share/bash-completion/completions/margbus"
install -m 0644 "$gen/_margbus" "$root/usr/share/zsh/vendor-completions/_margbus"
install -m 0644 "$gen/margbus.fish" "$root/usr/share/fish/vendor_completions.d/margbus.fish"
# copyright, changelogs (Debian's, and the project's own)
python3 deploy/copyright.py "$triple" > "$root/usr/share/doc/margbus/copyright"
gzip -9n < CHANGELOG.md > "$root/usr/share/doc/margbus/changelog.gz"
{
    echo "margbus ($version) unstable; urgency=medium"
    echo
    echo "  * Built from the margbus tree; the changes are in changelog.gz."
    echo
    echo " -- margbus developers <margbus@example.invalid>  $(git log -1 --format=%aD 2>/dev/null || date -R)"
} | gzip -9n > "$root/usr/share/doc/margbus/changelog.Debian.gz"
# the services are parts of margbus.target, enabled as one (its WantedBy is multi-user)
install -d "$root/usr/share/lintian/overrides"
cat > "$root/usr/share/lintian/overrides/margbus" <<'OVERRIDES'
# Each service is part of margbus.target (PartOf=, and the target Wants= them), which is what
# an operator enables: `systemctl enable --now margbus.target`. The target itself is
# WantedBy=multi-user.target.
margbus: systemd-service-file-refers-to-unusual-wantedby-target margbus.target *
OVERRIDES
(cd "$root" && find etc -type f | sed 's|^|/|' | sort) > "$root/DEBIAN/conffiles"
# the shared libraries' packages and versions, as dpkg-shlibdeps works them out (arm64: from
# the multiarch libc6:arm64 that deploy/cross.sh installs)
shl=$(mktemp -d)
trap 'rm -rf "$root" "$gen" "$shl"' EXIT
mkdir -p "$shl/debian/margbus/usr/bin"
printf 'Source: margbus\n\nPackage: margbus\nArchitecture: any\n' > "$shl/debian/control"
cp "$root/usr/bin/margbus" "$shl/debian/margbus/usr/bin/"
shlibs=$(cd "$shl" && dpkg-shlibdeps -O debian/margbus/usr/bin/margbus 2>/dev/null \
    | sed -n 's/^shlibs:Depends=//p')
[ -n "$shlibs" ] || { echo "deb.sh: dpkg-shlibdeps found no dependencies" >&2; exit 1; }
(cd "$root" && find usr lib -type f -print0 | sort -z | xargs -0 md5sum) > "$root/DEBIAN/md5sums"
size=$(du -sk "$root/usr" "$root/etc" "$root/lib" | awk '{s+=$1} END {print s}')
cat > "$root/DEBIAN/control" <<CONTROL
Package: margbus
Version: $version
Architecture: $arch
Maintainer: margbus developers <margbus@example.invalid>
Installed-Size: $size
Depends: $shlibs, adduser
Section: misc
Priority: optional
Description: real-time attitude service over shared memory
 An ingest (simulator, CSV replay, Linux IIO IMUs), estimators (afcf-plus,
 AFCF, EKF) and consumers (logger, controller) as separate processes that
 talk over iceoryx2 zero-copy shared memory.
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
