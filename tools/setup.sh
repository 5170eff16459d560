#!/usr/bin/env bash
# Bootstrap the project's virtual environment: system libraries first, then the
# Python packages from pyproject.toml (torch pinned to the CPU build 2.13.0).
set -euo pipefail
venv="${1:-.venv}"

missing=()
# open3d links against libusb-1.0; the report tests render PDFs with poppler.
ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || missing+=(libusb-1.0-0)
command -v pdftoppm >/dev/null 2>&1 || missing+=(poppler-utils)
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing system packages: ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
  else
    echo "setup: missing system packages: ${missing[*]}" >&2
    echo "setup: run: sudo apt-get install -y ${missing[*]}" >&2
    exit 1
  fi
fi

python3 -m venv "$venv"
"$venv/bin/python" -m pip install -q --upgrade pip
# torch first and pinned: an unpinned resolve would pull a multi-GB CUDA build.
"$venv/bin/python" -m pip install -q "torch==2.13.0"
# the default editable mode: src/ (which holds only metro/, linking the top-level folders)
# goes on sys.path, so a module or package folder added later imports without reinstalling
"$venv/bin/python" -m pip install -q -e ".[dev,dask]"
echo "setup: $venv ready"
