#!/usr/bin/env bash
# Creates tests/clients/.venv with the pinned requirements of the foreign clients the tests
# talk to (idempotent: a venv whose requirements stamp matches is reused). Needs python3 (>= 3.9) and PyPI, nothing else.
# Usage: tests/clients/setup.sh   → prints the venv's python path
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv"
stamp="$venv/.requirements.sha256"
want="$(sha256sum "$here/requirements.txt" | cut -d' ' -f1)"
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    echo "$venv/bin/python"
    exit 0
fi
rm -rf "$venv"
python3 -m venv "$venv" >&2
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/requirements.txt" >&2
echo "$want" > "$stamp"
echo "$venv/bin/python"
