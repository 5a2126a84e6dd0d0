#!/usr/bin/env bash
# Installs everything primctl needs on Debian 12 or 13 (Debian and PyPI packages), builds the C++ core and the
# Python package into ./.venv. Safe to run again: it only installs what is missing and rebuilds incrementally.
set -euo pipefail
cd "$(dirname "$0")/.."

sudo_cmd=""
if [ "$(id -u)" != 0 ]; then sudo_cmd="sudo"; fi

# Debian packages. Each entry is "name" or "alt1|alt2" (first one the archive knows wins), so the same list
# works on Debian 12 and 13.
debian_packages=(
  build-essential cmake ninja-build pkg-config git
  python3-dev python3-venv
  libeigen3-dev libgtest-dev
  liborocos-kdl-dev liburdfdom-dev liburdfdom-tools
  liblcm-dev libglib2.0-dev
  libosmesa6-dev graphviz
  openjdk-17-jdk-headless\|openjdk-21-jdk-headless
  openjdk-17-jre\|openjdk-21-jre
  xvfb xauth
  chromium fonts-dejavu-core
  iproute2 util-linux
)

if [ "${PRIMCTL_SKIP_APT:-0}" != 1 ]; then
  if ! command -v apt-get >/dev/null; then
    echo "setup: this script needs a Debian system with apt-get (found none)" >&2; exit 1
  fi
  $sudo_cmd apt-get update -q
  wanted=()
  for entry in "${debian_packages[@]}"; do
    chosen=""
    IFS='|' read -r -a alternatives <<< "$entry"
    for name in "${alternatives[@]}"; do
      policy="$(apt-cache policy "$name" 2>/dev/null || true)"
      if [[ "$policy" == *"Candidate: "[0-9]* ]]; then chosen="$name"; break; fi
    done
    if [ -z "$chosen" ]; then
      echo "setup: no Debian package found for '$entry' (looked up with apt-cache policy)" >&2; exit 1
    fi
    wanted+=("$chosen")
  done
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -q --no-install-recommends "${wanted[@]}"
fi

python="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$python" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -r requirements.txt
bash scripts/build.sh
echo "setup: done. The command line is .venv/bin/primctl; running the main job (primctl demo, then the live engine):"
if [ "${PRIMCTL_SETUP_NO_DEMO:-0}" != 1 ]; then
  .venv/bin/primctl demo
  # The same recording through the live engine process on LCM (multicast kept inside a network namespace).
  if [ "$(id -u)" = 0 ] && command -v unshare >/dev/null; then
    bash scripts/live-demo.sh --quiet
  else
    echo "setup: run 'bash scripts/live-demo.sh' (needs sudo) to see the live engine on the bundled recording"
  fi
fi
