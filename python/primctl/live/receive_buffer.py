"""The UDP receive buffer every LCM of primctl asks for (primd's, the controller's, the Foxglove bridge's, the bus
commands').

LCM's udpm provider takes the kernel's default socket buffer unless the URL says `recv_buf_size`: 208 KB on
Linux. A message is sent as a burst of UDP fragments, and all of them must fit in that buffer whenever the
receiving thread is not scheduled at once: measured on a busy 2-core machine (a publisher and a listener in one
namespace, 30 messages 50 ms apart), 5 of 30 state messages of 300 KB arrived and 1 of 30 of 1 MB, against 30 of
30 each with a 4 MB buffer; a replay at 8x lost frames now and then (4 of 4579). The engine's state messages are
40-80 KB in a session, up to a few hundred KB for a long segment, and a full snapshot reaches 15 MB.
"""

from __future__ import annotations

import os

# What is asked for: 4 MB, the kernel doubling it for its bookkeeping. Capped by net.core.rmem_max, which a user
# raises with `sysctl -w net.core.rmem_max=4194304` (LCM warns when it gets less than the URL asks for).
RECEIVE_BUFFER = 4 * 1024 * 1024
RMEM_MAX = "/proc/sys/net/core/rmem_max"
# LCM's own default URL, for an empty one (LCM_DEFAULT_URL, where set, is what LCM takes instead).
LCM_DEFAULT = "udpm://239.255.76.67:7667?ttl=0"


def kernel_limit(path: str = RMEM_MAX) -> int | None:
    """The largest receive buffer the kernel gives a socket that asks (net.core.rmem_max), None where unknown."""
    try:
        with open(path, encoding="ascii") as f:
            return int(f.read().strip())
    except (OSError, ValueError):
        return None


def receiving_url(url: str, limit: int | None = None) -> str:
    """The URL an LCM of primctl opens for `url` (empty: LCM's default): a udpm URL that does not say its
    receive buffer gets recv_buf_size, as much as the kernel gives up to RECEIVE_BUFFER; every other URL (another
    provider, a buffer the user chose) is as given."""
    url = url or os.environ.get("LCM_DEFAULT_URL", "") or LCM_DEFAULT
    scheme, _, rest = url.partition("://")
    if scheme != "udpm":
        return url
    address, _, query = rest.partition("?")
    if any(option.split("=", 1)[0] == "recv_buf_size" for option in query.split("&")):
        return url
    limit = kernel_limit() if limit is None else limit
    size = RECEIVE_BUFFER if limit is None else max(1, min(RECEIVE_BUFFER, limit))
    return f"{scheme}://{address}?{query + '&' if query else ''}recv_buf_size={size}"


def small_buffer_note(limit: int | None = None) -> str | None:
    """A line for the console where the kernel gives less than RECEIVE_BUFFER (None otherwise)."""
    limit = kernel_limit() if limit is None else limit
    if limit is None or limit >= RECEIVE_BUFFER:
        return None
    return (f"the kernel gives LCM a receive buffer of {limit // 1024} KB at most (net.core.rmem_max): on a busy "
            f"machine frames and the engine's state messages may be lost and asked for again; "
            f"`sysctl -w net.core.rmem_max={RECEIVE_BUFFER}` raises it")
