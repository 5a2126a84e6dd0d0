#!/usr/bin/env bash
# The live engine on the bundled recording, inside a private network namespace so that LCM's UDP multicast
# stays on this machine: primd is started, 86_01 is replayed into it at the given speed (default 4x), the
# notices are printed, and what it learns goes into out/demo/live.sqlite. Needs root (or sudo) for unshare.
# Extra arguments go to `primctl start` (e.g. --virtual-markers, --speed 1).
set -euo pipefail
cd "$(dirname "$0")/.."
run_as_root=""
if [ "$(id -u)" != 0 ]; then run_as_root="sudo"; fi
mkdir -p out/demo
recipe='ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; exec "$@"'
exec $run_as_root unshare -n sh -c "$recipe" sh .venv/bin/primctl start --url 'udpm://239.255.76.67:7667?ttl=0' \
  --speed 4 --kb out/demo/live.sqlite "$@"
