"""Runs inside a private network namespace (Chromium's own traffic stays in it): a live view (primctl.view.live,
no engine) shown in Debian's headless Chromium, closed and served again on the same port by a new view, as when
`primctl start` is run again after a session ended (its engine died, or it was stopped) while the page stays
open. Prints one JSON line: what the page showed of the first view, and of the second once its event stream
reconnected.

    view_reconnect.py
"""

import json
import sys
import time
import types

from live_view import READ_PAGE, headless_chromium

from primctl.kinematics.body import default_body
from primctl.view.live import LiveView, listening_socket

TREE_NODES = "JSON.stringify([...document.querySelectorAll('#tree g.node')].map(g => g.id))"


def formed(view, node, segment):
    view.formed(types.SimpleNamespace(node=node, parent=0, num_members=3, segment=segment))


def drawn(view, version, timeout=30.0):
    view.fresh("drawings")  # (asked for, as a page would: no page is open yet)
    deadline = time.time() + timeout
    while view.versions["drawings"] < version and time.time() < deadline:
        time.sleep(0.05)


def seen_until(page, done, timeout=30.0):
    """The page's state (READ_PAGE and its tree's nodes) once done(state) holds, or at the timeout."""
    deadline = time.time() + timeout
    while True:
        value = page.evaluate(READ_PAGE)
        seen = json.loads(value) if value else {"texts": []}
        seen["tree"] = json.loads(page.evaluate(TREE_NODES) or "[]")
        if done(seen) or time.time() > deadline:
            return seen
        time.sleep(0.1)


def main():
    probe = listening_socket(0)  # a free port, closed again: both views are served on it
    port = probe.getsockname()[1]
    probe.close()
    first = LiveView(default_body(), port=port)
    for node in (1, 2, 3):  # one drawing after each, so that the first view's drawings reach version 3
        formed(first, node, node)
        drawn(first, node)
    with headless_chromium() as page:
        page.call("Page.navigate", url=first.url)
        before = seen_until(page, lambda s: "tree-node-3" in s["tree"] and len(s["texts"]) == 3)
        first.close()
        time.sleep(1.0)  # (the page's event stream broken, its reconnection pending)
        second = LiveView(default_body(), port=port)  # the next session: one primitive so far
        assert second.url == first.url, (second.url, first.url)
        formed(second, 1, 1)
        drawn(second, 1)
        after = seen_until(page, lambda s: "tree-node-1" in s["tree"] and "tree-node-3" not in s["tree"]
                           and len(s["texts"]) == 1, timeout=40)
        second.close()
    print(json.dumps({"before": before, "after": after}))


if __name__ == "__main__":
    sys.exit(main())
