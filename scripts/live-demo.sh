#!/usr/bin/env bash
# The live engine on the bundled recording, inside a private network namespace so that LCM's UDP multicast
# stays on this machine (`primctl start --isolated`): primd is started, 86_01 is replayed into it at the given
# speed (default 2x), the notices are printed, the live view is served on http://127.0.0.1:8765/ (opened in the
# browser when there is a display), and what it learns goes into out/demo/live.sqlite. Needs root (or sudo).
# Extra arguments go to `primctl start` (e.g. --virtual-markers, --speed 1, --no-view).
set -euo pipefail
cd "$(dirname "$0")/.."
run_as_root=""
if [ "$(id -u)" != 0 ]; then run_as_root="sudo"; fi
mkdir -p out/demo
exec $run_as_root .venv/bin/primctl start --isolated --url 'udpm://239.255.76.67:7667?ttl=0' \
  --speed 2 --kb out/demo/live.sqlite "$@"
