#!/usr/bin/env bash
# One entry point for a fresh Debian 12 machine: installs whatever is missing, then runs.
#   ./run.sh demo [ARGS]   the main job on the bundled default objects
#   ./run.sh test [ARGS]   lint and the test suite (what CI runs)
#   ./run.sh setup         only install
#   ./run.sh bench         the benchmarks under bench/ (slow; prints figures)
set -euo pipefail
cd "$(dirname "$0")"
ROOT=$(pwd)
VENV="$ROOT/.venv"
PYOPENGL_FIX="PyOpenGL==3.1.10"   # pyrender pins 3.1.0, which cannot load EGL/OSMesa
APT_PACKAGES=(libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 libglib2.0-0)

install_system() {
  local missing=()
  for p in "${APT_PACKAGES[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
      echo "installing system packages: ${missing[*]}" >&2
      # Wait for another apt run rather than fail; rendering needs only one of EGL/OSMesa,
      # so a failed install is a warning here and a clear error later if nothing renders.
      if ! { DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 update -qq &&
             DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 install -y -qq \
               --no-install-recommends "${missing[@]}" >/dev/null; }; then
        echo "warning: could not install ${missing[*]}" >&2
      fi
    else
      echo "warning: missing system packages ${missing[*]} (run as root, or apt-get install them)" >&2
    fi
  fi
}

install_python() {
  local py=${PYTHON:-python3}
  if [ ! -x "$VENV/bin/python" ]; then
    echo "creating $VENV" >&2
    "$py" -m venv "$VENV"
  fi
  local stamp="$VENV/.fd_setup_stamp"
  local want
  want=$(cat requirements.txt requirements-dev.txt requirements-assets.txt requirements-interfaces.txt setup.py \
         | sha256sum | cut -d' ' -f1)
  if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "installing Python packages into $VENV" >&2
    "$VENV/bin/python" -m pip install -q --upgrade pip
    "$VENV/bin/python" -m pip install -q -r requirements.txt
    "$VENV/bin/python" -m pip install -q -r requirements-dev.txt
    "$VENV/bin/python" -m pip install -q -r requirements-interfaces.txt
    "$VENV/bin/python" -m pip install -q --no-deps -r requirements-assets.txt
    "$VENV/bin/python" -m pip install -q "$PYOPENGL_FIX" 2>&1 | grep -v "dependency conflicts\|pyrender 0.1.45 requires" || true
    "$VENV/bin/python" -m pip install -q --no-deps --no-build-isolation -e .
    echo "$want" > "$stamp"
  fi
}

setup() {
  install_system
  install_python
}

export PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl}
cmd=${1:-demo}
shift || true
case "$cmd" in
  setup) setup ;;
  demo) setup; exec "$VENV/bin/fd-active-recog" demo "$@" ;;
  test)
    setup
    "$VENV/bin/ruff" check fd_active_recog test bench setup.py
    exec "$VENV/bin/python" -m pytest -q "$@" test
    ;;
  bench)
    setup
    for b in bench/*.py; do echo "== $b"; "$VENV/bin/python" "$b" "$@"; done
    ;;
  *) echo "usage: ./run.sh {demo|test|setup|bench} [ARGS]" >&2; exit 2 ;;
esac
