#!/bin/sh
# The peers of `uavbench bench env --peers`, each in its own venv beside .venv (never in it), at the versions
# the table was measured with (requirements-*.txt: every package pinned, jax the CPU build from PyPI).
# Usage: bench/speed/peers/setup.sh [PYTHON] [DIR]  (default python3.11 and the repository root)
set -eu
PY=${1:-python3.11}
HERE=$(cd "$(dirname "$0")" && pwd)
DIR=${2:-$(cd "$HERE/../../.." && pwd)}
for peer in jumanji pogema; do
    venv="$DIR/.venv-peers-$peer"
    test -x "$venv/bin/python" || "$PY" -m venv "$venv"
    "$venv/bin/pip" install -q --upgrade pip
    "$venv/bin/pip" install -q -r "$HERE/requirements-$peer.txt"
    "$venv/bin/python" "$HERE/run_$peer.py" </dev/null >/dev/null  # imports, prints its versions, ends
    echo "$peer: $venv"
done
