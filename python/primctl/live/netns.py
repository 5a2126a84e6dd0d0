"""Private network namespaces for trying LCM's UDP multicast on one machine without it leaving the machine:
the namespace has only a loopback interface, with multicast routed onto it."""

from __future__ import annotations

RECIPE = 'ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; exec "$@"'
TEST_URL = "udpm://239.255.76.67:7667?ttl=0"


def in_namespace(command) -> list[str]:
    """The argv that runs `command` (a list) inside a new private network namespace (needs root and unshare)."""
    return ["unshare", "-n", "sh", "-c", RECIPE, "sh", *map(str, command)]
