#!/usr/bin/env bash
# iceoryx2's own command line tools, version 0.10.0 (the iceoryx2 margbus is built on), for
# the tests: the `iox2` on PATH if it is that version, else installed once from crates.io
# into target/tools. Prints the path of `iox2`. A debug build: the tests only list and count
# with the tools, and it compiles in 38 s where a release build takes 68 s (2 cores).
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
    cargo install --debug --quiet --locked --root "$root" iceoryx2-cli --version "$want" >&2
fi
echo "$root/bin/iox2"
