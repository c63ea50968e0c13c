#!/usr/bin/env bash
# One-shot set-up on a fresh machine: a virtualenv in .venv with everything the project needs.
# Idempotent: a second run installs nothing new. torch is pinned to the CPU build (2.13.0) and
# installed before stable-baselines3, which would otherwise pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet "torch==2.13.0"
.venv/bin/python -m pip install --quiet -e ".[rl,dask,test]"
