#!/usr/bin/env bash
# iceoryx2's own command line tools, version 0.10.0 (the iceoryx2 margbus is built on), for
# the tests: the `iox2` on PATH if it is that version, else installed once from crates.io
# into target/tools (a few minutes on 2 cores). Prints the path of `iox2`.
set -euo pipefail
want="0.10.0"
if command -v iox2 >/dev/null && [ "$(iox2 --version 2>/dev/null)" = "iox2 $want" ] \
    && command -v iox2-service >/dev/null; then
    command -v iox2
    exit 0
fi
root="$(cd "$(dirname "$0")/../.." && pwd)/target/tools"
# Tests running at the same time ask at the same time: one installs, the others wait here.
mkdir -p "$root"
exec 9<"$root"
flock 9
if [ ! -x "$root/bin/iox2" ] || [ ! -x "$root/bin/iox2-service" ]; then
    cargo install --quiet --locked --root "$root" iceoryx2-cli --version "$want" >&2
fi
echo "$root/bin/iox2"
