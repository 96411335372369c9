#!/usr/bin/env bash
# Creates plugins/python/.venv with the pinned requirements (idempotent: a venv whose
# requirements stamp matches is reused). Needs python3 (>= 3.9) and PyPI, nothing else.
# Usage: plugins/python/setup.sh [DIR]   → prints the venv's python path (DIR/.venv)
set -euo pipefail
# A directory with its own requirements.txt may be given (tests/clients/ uses this).
here="$(cd "${1:-$(dirname "$0")}" && pwd)"
venv="$here/.venv"
stamp="$venv/.requirements.sha256"
want="$(sha256sum "$here/requirements.txt" | cut -d' ' -f1)"
# The tests run several at a time and each asks for its venv: one builds it, the others wait
# on this lock (held on the directory itself, so no lock file is left) and then reuse it.
exec 9<"$here"
flock 9
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    echo "$venv/bin/python"
    exit 0
fi
rm -rf "$venv"
# --no-compile: Python compiles a module the first time it is imported; compiling every
# installed file up front took more than half the set-up's CPU (tests/clients: 23 s → 10 s)
python3 -m venv "$venv" >&2
"$venv/bin/python" -m pip install --no-compile --quiet --disable-pip-version-check -r "$here/requirements.txt" >&2
echo "$want" > "$stamp"
echo "$venv/bin/python"
