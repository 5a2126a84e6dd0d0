#!/usr/bin/env bash
# Memory over many streams of one listening session: `primctl start --source lcm --joints-like 86_01 --kb`, then
# 86_01 and 86_09 replayed in turn ROUNDS times (each replay a new stream, numbered from frame 0 again), the
# resident memory of the controller and of primd (and primd's peak) after each pair, with the knowledge base's
# nodes, kept segments (exemplars) and segments; then the same through the session's end.
#
#     bash benchmarks/bench_session_memory.sh [ROUNDS] [SPEED] [CONFIG]
#
# Defaults 25 rounds at 30 times real time. CONFIG: a TOML file for `start --config` (a bounded tree, e.g.
# [tree] max_kept_exemplars = 60, max_nodes = 25, to tell growth of the learned state from a leak). Runs itself in
# a private network namespace (needs root): LCM's multicast never leaves it. PRIMCTL_PRIMD=path runs another
# primd (a wrapper running it under heaptrack, say).
set -euo pipefail
case "${1:-}" in -h|--help) sed -n '2,12p' "$0" | cut -c3-; exit 0 ;; esac
cd "$(dirname "$0")/.."
rounds="${1:-25}" speed="${2:-30}" config="${3:-}"
if [ -z "${PRIMCTL_IN_NAMESPACE:-}" ]; then
  exec env PRIMCTL_IN_NAMESPACE=1 unshare -n sh -c \
    'ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; exec "$@"' \
    sh bash "$0" "$rounds" "$speed" "$config"
fi
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cmu=python/primctl/data/cmu
.venv/bin/primctl start --source lcm --joints-like "$cmu/86_01.amc.gz" --kb "$work/kb.sqlite" \
  ${config:+--config "$config"} --quiet --no-view > "$work/session.log" 2>&1 &
session=$!
sleep 6
primd="$(pgrep -P "$session" | head -1)"
mib() { awk -v key="$2:" '$1 == key {printf "%.1f", $2 / 1024}' "/proc/$1/status" 2>/dev/null || true; }
held() {
  .venv/bin/python -c "import sqlite3, sys
db = sqlite3.connect('file:' + sys.argv[1] + '?mode=ro', uri=True)
print(*(db.execute(f'SELECT COUNT(*) FROM {t}').fetchone()[0] for t in ('nodes', 'exemplars', 'segments')))" \
    "$work/kb.sqlite" 2>/dev/null || true
}
echo "round controller_MiB primd_MiB primd_peak_MiB nodes kept_segments segments"
echo "0 $(mib "$session" VmRSS) $(mib "$primd" VmRSS) $(mib "$primd" VmHWM)"
for round in $(seq 1 "$rounds"); do
  for take in 86_01 86_09; do
    .venv/bin/primctl replay "$cmu/$take.amc.gz" --speed "$speed" > /dev/null 2>&1
  done
  sleep 2
  echo "$round $(mib "$session" VmRSS) $(mib "$primd" VmRSS) $(mib "$primd" VmHWM) $(held)"
done
kill -INT "$session"
for tick in 1 2 3 4 5 6 7 8; do
  sleep 0.25
  [ -e "/proc/$primd" ] || break
  echo "end +${tick}/4 s: controller $(mib "$session" VmRSS), primd $(mib "$primd" VmRSS) (peak $(mib "$primd" VmHWM))"
done
wait "$session" || true
tail -c 400 "$work/session.log"
