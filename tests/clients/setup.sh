#!/usr/bin/env bash
# Creates tests/clients/.venv with the pinned requirements of the foreign clients the tests
# talk to (the plug-ins' venv script, on this directory). Prints the venv's python path.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
exec "$here/../../plugins/python/setup.sh" "$here"
