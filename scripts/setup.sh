#!/usr/bin/env bash
# Set up retargetkit in ./.venv: system libraries (offscreen OpenGL, browser for
# viewer tests), the CPU build of torch, the package, its built-in plugins and
# the robot bundles (Torobo, the whole G1 and the upper-body G1).  Usage: bash scripts/setup.sh [--test]
set -euo pipefail
cd "$(dirname "$0")/.."
WITH_TEST=0
[[ "${1:-}" == "--test" ]] && WITH_TEST=1

# System packages (Debian/Ubuntu), only those missing; needs root or sudo.
pkgs=()
while read -r p; do
  [[ -z "$p" || "$p" == \#* ]] && continue
  [[ $WITH_TEST == 0 && "$p" == *"# test"* ]] && continue
  name="${p%% *}"
  dpkg -s "$name" >/dev/null 2>&1 || pkgs+=("$name")
done < .ci/apt-packages.txt
if (( ${#pkgs[@]} )); then
  SUDO=""; [[ $(id -u) != 0 ]] && SUDO="sudo"
  if command -v apt-get >/dev/null && { [[ -z $SUDO ]] || command -v sudo >/dev/null; }; then
    echo "installing system packages: ${pkgs[*]}"
    $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${pkgs[@]}" >/dev/null
  else
    echo "warning: please install these system packages: ${pkgs[*]}" >&2
  fi
fi

PY=${PYTHON:-python3}
[[ -x .venv/bin/python ]] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
extra=""; [[ $WITH_TEST == 1 ]] && extra="[test]"
.venv/bin/python -m pip install -q "torch==2.13.0" -e ".${extra}" -e robots/torobo -e robots/g1 -e robots/g1_upper
echo "retargetkit is set up in .venv (activate: . .venv/bin/activate)"
