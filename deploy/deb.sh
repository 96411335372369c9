#!/usr/bin/env bash
# The Debian packages of margbus for amd64 or arm64, with dpkg-deb:
#
#   deploy/deb.sh amd64 [OUT_DIR]   # from target/release
#   deploy/deb.sh arm64 [OUT_DIR]   # from target/cross/aarch64-unknown-linux-gnu/release
#                                   # (deploy/cross.sh aarch64 build -p margbus -p margbus-bridge
#                                   #  -p margbus-mavlink -p margbus-viz first)
#
# margbus: /usr/bin/margbus (it runs every process: `margbus ingest …`), the systemd units
#   of the ingest, estimator, logger and controller, margbus.target, the sandbox every
#   margbus service runs in (margbus-.service.d/), the tmpfiles.d entry of their shared
#   iceoryx2 directory, the IMU drop-in (as an example), the configurations as conffiles in
#   /etc/margbus/, the udev rule for IIO devices; the `margbus` system user (postinst; purge
#   removes it and its state).
# margbus-network: the network edge, so that margbus links no Zenoh, Foxglove or MAVLink
#   code: margbus-bridge, margbus-mavlink and margbus-viz with their units and configurations.
# margbus-dbgsym, margbus-network-dbgsym: the debug information split off the executables, as
#   dh_strip does (/usr/lib/debug/.build-id/).
# Each has its manual pages and completions (generated from the clap definitions by the
# host's build: they are the same on every architecture), the changelogs and a DEP-5
# copyright of every crate linked in (deploy/copyright.py). Prints the paths of the .debs.
set -euo pipefail
cd "$(dirname "$0")/.."
arch=${1:?usage: deploy/deb.sh amd64|arm64 [OUT_DIR]}
out=${2:-target/deb}
case "$arch" in
    amd64) bindir=${MARGBUS_BIN_DIR:-target/release}; tool=
        triple=x86_64-unknown-linux-gnu ;;
    arm64) bindir=${MARGBUS_BIN_DIR:-target/cross/aarch64-unknown-linux-gnu/release}
        tool=aarch64-linux-gnu-; triple=aarch64-unknown-linux-gnu ;;
    *) echo "deb.sh: arch must be amd64 or arm64" >&2; exit 2 ;;
esac
CORE_BINS=(margbus)
NET_BINS=(margbus-bridge margbus-mavlink margbus-viz)
for b in "${CORE_BINS[@]}" "${NET_BINS[@]}"; do
    [ -x "$bindir/$b" ] || { echo "deb.sh: $bindir/$b is not built" >&2; exit 2; }
done
# the manual pages come from executables that run here: the host's build if there is one
# (the arm64 ones run too, through binfmt_misc)
docs_dir=${MARGBUS_DOCS_BIN_DIR:-target/release}
[ -x "$docs_dir/margbus" ] || docs_dir=$bindir
version=$(sed -n 's/^version = "\(.*\)"/\1/p' launcher/Cargo.toml | head -1)
maintainer="margbus developers <margbus@example.invalid>"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
umask 022
mkdir -p "$out"

# the unit files of deploy/systemd: `margbus X` runs the core processes, the bridges are
# executables of their own
unit() { sed -e 's#/usr/local/bin/margbus-\(ingest\|estimator\|logger\|controller\) #/usr/bin/margbus \1 #' \
             -e 's|/usr/local/bin/|/usr/bin/|' "$1"; }

# binary PKG_ROOT DBG_ROOT NAME: installs NAME stripped, its debug information by build id
binary() {
    local root=$1 dbg=$2 name=$3 id
    install -D -m 0755 "$bindir/$name" "$root/usr/bin/$name"
    id=$("${tool}readelf" -n "$root/usr/bin/$name" | sed -n 's/^ *Build ID: \([0-9a-f]*\)$/\1/p')
    [ -n "$id" ] || { echo "deb.sh: $name has no build id" >&2; exit 1; }
    local d=$dbg/usr/lib/debug/.build-id/${id:0:2}
    install -d "$d"
    "${tool}objcopy" --only-keep-debug --compress-debug-sections "$root/usr/bin/$name" "$d/${id:2}.debug"
    chmod 0644 "$d/${id:2}.debug"
    "${tool}strip" --remove-section=.comment --remove-section=.note --strip-unneeded \
        "$root/usr/bin/$name"
    "${tool}objcopy" --add-gnu-debuglink="$d/${id:2}.debug" "$root/usr/bin/$name"
    echo "$id" >> "$dbg.ids"
}

# manual EXE: its pages and completions into the package root ($1)
manual() {
    local root=$1 exe=$2 gen=$work/gen-$2 m
    rm -rf "$gen"
    if [ "$exe" = margbus ]; then
        "$docs_dir/margbus" generate-docs "$gen" >/dev/null
    else
        "$docs_dir/$exe" --generate-docs "$gen" >/dev/null
    fi
    install -d "$root/usr/share/man/man1" "$root/usr/share/bash-completion/completions" \
        "$root/usr/share/zsh/vendor-completions" "$root/usr/share/fish/vendor_completions.d"
    for m in "$gen"/*.1; do gzip -9n < "$m" > "$root/usr/share/man/man1/$(basename "$m").gz"; done
    install -m 0644 "$gen/$exe.bash" "$root/usr/share/bash-completion/completions/$exe"
    install -m 0644 "$gen/_$exe" "$root/usr/share/zsh/vendor-completions/_$exe"
    install -m 0644 "$gen/$exe.fish" "$root/usr/share/fish/vendor_completions.d/$exe.fish"
}

# docs PKG ROOT CARGO_PACKAGE…: copyright, changelogs, the lintian overrides
docs() {
    local pkg=$1 root=$2; shift 2
    local doc=$root/usr/share/doc/$pkg
    install -d "$doc" "$root/usr/share/lintian/overrides"
    python3 deploy/copyright.py "$triple" "$@" > "$doc/copyright"
    gzip -9n < CHANGELOG.md > "$doc/changelog.gz"
    {
        echo "$pkg ($version) unstable; urgency=medium"
        echo
        echo "  * Built from the margbus tree; the changes are in changelog.gz."
        echo
        echo " -- $maintainer  $(git log -1 --format=%aD 2>/dev/null || date -R)"
    } | gzip -9n > "$doc/changelog.Debian.gz"
    # the services are parts of margbus.target, enabled as one (its WantedBy is multi-user)
    cat > "$root/usr/share/lintian/overrides/$pkg" <<OVERRIDES
# Each service is part of margbus.target (PartOf=, and the target Wants= the core ones),
# which is what an operator enables: \`systemctl enable --now margbus.target\`; a network
# service joins it with \`systemctl enable margbus-<bridge>\`. The target itself is
# WantedBy=multi-user.target.
$pkg: systemd-service-file-refers-to-unusual-wantedby-target margbus.target *
OVERRIDES
}

# shlibs ROOT BIN…: the shared libraries' packages and versions, as dpkg-shlibdeps works them
# out (arm64: from the multiarch libc6:arm64 that deploy/cross.sh installs)
shlibs() {
    local root=$1 s=$work/shlibs; shift
    rm -rf "$s" && mkdir -p "$s/debian/p/usr/bin"
    printf 'Source: margbus\n\nPackage: p\nArchitecture: any\n' > "$s/debian/control"
    local b; for b in "$@"; do cp "$root/usr/bin/$b" "$s/debian/p/usr/bin/"; done
    local deps
    deps=$(cd "$s" && dpkg-shlibdeps -O debian/p/usr/bin/* 2>/dev/null | sed -n 's/^shlibs:Depends=//p')
    [ -n "$deps" ] || { echo "deb.sh: dpkg-shlibdeps found no dependencies" >&2; exit 1; }
    echo "$deps"
}

# build ROOT PKG [XZ_LEVEL]: md5sums, conffiles, Installed-Size, dpkg-deb; control and
# scripts are there. xz at level 1 by default: 5-6 times faster than dpkg-deb's 6 on these
# packages, for 20-30 % more bytes (measured on the amd64 build).
build() {
    local root=$1 pkg=$2 level=${3:-1} size
    chmod 0755 "$root"
    (cd "$root" && find . -path ./DEBIAN -prune -o -type f -print0 | sed -z 's|^\./||' \
        | grep -zv '^etc/' | sort -z | xargs -0 md5sum) > "$root/DEBIAN/md5sums"
    if [ -d "$root/etc" ]; then
        (cd "$root" && find etc -type f | sed 's|^|/|' | sort) > "$root/DEBIAN/conffiles"
    fi
    size=$(du -sk --exclude=DEBIAN "$root" | awk '{print $1}')
    sed -i "s/^Installed-Size: .*/Installed-Size: $size/" "$root/DEBIAN/control"
    local deb=$out/${pkg}_${version}_${arch}.deb
    dpkg-deb --root-owner-group -Zxz -z"$level" --build "$root" "$deb" >/dev/null
    echo "$deb"
}

# dbgsym PKG ROOT: the -dbgsym package of PKG from its split debug information
dbgsym() {
    local pkg=$1 dbg=$2
    install -d "$dbg/DEBIAN" "$dbg/usr/share/doc"
    ln -s "$pkg" "$dbg/usr/share/doc/$pkg-dbgsym"
    cat > "$dbg/DEBIAN/control" <<CONTROL
Package: $pkg-dbgsym
Source: margbus
Version: $version
Auto-Built-Package: debug-symbols
Architecture: $arch
Maintainer: $maintainer
Installed-Size: 0
Depends: $pkg (= $version)
Section: debug
Priority: optional
Description: debug symbols for $pkg
Build-Ids: $(sort "$dbg.ids" | tr '\n' ' ' | sed 's/ $//')
CONTROL
    # the debug sections are compressed already (objcopy): xz's fastest level, since more
    # effort gained under 1 % (39.06 MB at level 6 against 39.38 MB at 1, in 40 s against 23 s)
    build "$dbg" "$pkg-dbgsym" 0
}

# ---- margbus ----
core=$work/margbus
install -d "$core/DEBIAN" "$core/etc/margbus" "$core/lib/systemd/system/margbus-.service.d" \
    "$core/lib/udev/rules.d" "$core/usr/lib/tmpfiles.d" "$core/usr/share/doc/margbus"
binary "$core" "$work/margbus-dbg" margbus
for c in ingest ingest-icm42688 estimator filter-params logger controller; do
    install -m 0644 "deploy/config/$c.toml" "$core/etc/margbus/"
done
for u in ingest estimator logger controller; do
    unit "deploy/systemd/margbus-$u.service" > "$core/lib/systemd/system/margbus-$u.service"
done
install -m 0644 deploy/systemd/margbus.target "$core/lib/systemd/system/"
install -m 0644 deploy/systemd/margbus-.service.d/10-sandbox.conf \
    "$core/lib/systemd/system/margbus-.service.d/"
install -m 0644 deploy/tmpfiles/margbus.conf "$core/usr/lib/tmpfiles.d/"
# the IMU drop-in is shipped beside the unit, disabled (.example): enable by copying it to
# /etc/systemd/system/margbus-ingest.service.d/iio.conf
unit deploy/systemd/margbus-ingest.service.d/iio.conf \
    > "$core/usr/share/doc/margbus/margbus-ingest-iio.conf.example"
install -m 0644 deploy/udev/90-margbus-iio.rules "$core/lib/udev/rules.d/"
install -m 0644 deploy/dt/icm42688-spi0-overlay.dts "$core/usr/share/doc/margbus/"
manual "$core" margbus
docs margbus "$core" margbus
cat > "$core/DEBIAN/control" <<CONTROL
Package: margbus
Version: $version
Architecture: $arch
Maintainer: $maintainer
Installed-Size: 0
Depends: $(shlibs "$core" margbus), adduser
Section: misc
Priority: optional
Description: real-time attitude service over shared memory
 An ingest (simulator, CSV replay, Linux IIO IMUs), estimators (afcf-plus,
 AFCF, EKF) and consumers (logger, controller) as separate processes that
 talk over iceoryx2 zero-copy shared memory, each a sandboxed systemd
 service. The network bridges are in margbus-network.
CONTROL
cat > "$core/DEBIAN/postinst" <<'SCRIPT'
#!/bin/sh
set -e
if [ "$1" = configure ]; then
    if ! getent passwd margbus >/dev/null; then
        adduser --system --group --home /var/lib/margbus --no-create-home margbus >/dev/null
    fi
    install -d -o margbus -g margbus -m 0750 /var/lib/margbus
    if [ -d /run/systemd/system ]; then
        systemd-tmpfiles --create margbus.conf || true
        systemctl daemon-reload || true
    fi
    if command -v udevadm >/dev/null; then udevadm control --reload || true; fi
fi
SCRIPT
cat > "$core/DEBIAN/prerm" <<'SCRIPT'
#!/bin/sh
set -e
if [ -d /run/systemd/system ] && [ "$1" = remove ]; then
    deb-systemd-invoke stop margbus.target >/dev/null || true
fi
SCRIPT
cat > "$core/DEBIAN/postrm" <<'SCRIPT'
#!/bin/sh
set -e
if [ -d /run/systemd/system ]; then systemctl daemon-reload || true; fi
if [ "$1" = purge ]; then
    # the state (logs, summaries), the shared iceoryx2 directory and any segment left in
    # /dev/shm by a service that was killed, then the user
    rm -rf /var/lib/margbus /run/margbus
    if getent passwd margbus >/dev/null; then
        find /dev/shm -maxdepth 1 -user margbus -delete 2>/dev/null || true
        if command -v deluser >/dev/null; then deluser --system --quiet margbus >/dev/null || true; fi
    fi
    if getent group margbus >/dev/null && command -v delgroup >/dev/null; then
        delgroup --system --quiet margbus >/dev/null || true
    fi
fi
SCRIPT
chmod 0755 "$core/DEBIAN/postinst" "$core/DEBIAN/prerm" "$core/DEBIAN/postrm"
build "$core" margbus
dbgsym margbus "$work/margbus-dbg"

# ---- margbus-network ----
net=$work/margbus-network
install -d "$net/DEBIAN" "$net/etc/margbus" "$net/lib/systemd/system"
for b in "${NET_BINS[@]}"; do
    n=${b#margbus-}
    binary "$net" "$work/margbus-network-dbg" "$b"
    install -m 0644 "deploy/config/$n.toml" "$net/etc/margbus/"
    unit "deploy/systemd/$b.service" > "$net/lib/systemd/system/$b.service"
    manual "$net" "$b"
done
docs margbus-network "$net" "${NET_BINS[@]}"
cat >> "$net/usr/share/lintian/overrides/margbus-network" <<'OVERRIDES'
# Not the C libyaml: unsafe-libyaml, its Rust translation, which zenoh-config links in
# through serde_yaml (not optional in zenoh 1.10). Rust crates are linked statically; the
# copyright file names it with its version.
margbus-network: embedded-library libyaml [usr/bin/margbus-bridge]
OVERRIDES
cat > "$net/DEBIAN/control" <<CONTROL
Package: margbus-network
Version: $version
Architecture: $arch
Maintainer: $maintainer
Installed-Size: 0
Depends: $(shlibs "$net" "${NET_BINS[@]}"), margbus (= $version)
Section: misc
Priority: optional
Description: network bridges of the margbus attitude service
 margbus-bridge (margbus topics to and from other machines over Zenoh),
 margbus-mavlink (the attitude and IMU as MAVLink 2 to a ground station) and
 margbus-viz (a live Foxglove WebSocket view), each a sandboxed systemd
 service that joins margbus.target when enabled.
CONTROL
cat > "$net/DEBIAN/postinst" <<'SCRIPT'
#!/bin/sh
set -e
if [ "$1" = configure ] && [ -d /run/systemd/system ]; then systemctl daemon-reload || true; fi
SCRIPT
cat > "$net/DEBIAN/prerm" <<'SCRIPT'
#!/bin/sh
set -e
if [ -d /run/systemd/system ] && [ "$1" = remove ]; then
    deb-systemd-invoke stop margbus-bridge.service margbus-mavlink.service \
        margbus-viz.service >/dev/null || true
fi
SCRIPT
cat > "$net/DEBIAN/postrm" <<'SCRIPT'
#!/bin/sh
set -e
if [ -d /run/systemd/system ]; then systemctl daemon-reload || true; fi
SCRIPT
chmod 0755 "$net/DEBIAN/postinst" "$net/DEBIAN/prerm" "$net/DEBIAN/postrm"
build "$net" margbus-network
dbgsym margbus-network "$work/margbus-network-dbg"
