"""Runs inside a private network namespace: `primctl start` on the bundled recording with its live view, and
Debian's Chromium (headless) showing the page, driven over the DevTools protocol. Every 100 ms it reads from the
page the notices shown and the fill colour of every tree node; it saves screenshots. Prints one JSON line.

    live_view.py ARTIFACT_FOLDER [KB]

With KB the session continues that knowledge base (its primitives' names shown) and lingers after the
recording: the helper then clicks the tree's first named node (or its first primitive), reads the playback's
progress every 100 ms until the GIF plays, takes a screenshot and ends the session with Ctrl-C.
"""

import base64
import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

import websocket

URL = "udpm://239.255.76.67:7667?ttl=0"
DEBUG_PORT = 9229
READ_PAGE = """JSON.stringify({
  notices: [...document.querySelectorAll('#notices li')].map(li => li.className),
  texts: [...document.querySelectorAll('#notices li')].map(li => li.textContent),
  fills: Object.fromEntries([...document.querySelectorAll('#tree g.node, #graph g.node')].map(g => {
      const shape = g.querySelector('ellipse, polygon');
      return [g.id, shape ? shape.getAttribute('fill') : null]; })),
  skeleton: document.getElementById('skeleton').dataset.version || null,
  current: document.getElementById('current').textContent,
  primitive: document.getElementById('primitive-name').textContent,
  named: document.getElementById('primitive-how').textContent.startsWith('primitive '),
  timeline: [...document.querySelectorAll('#timeline rect')].map(r => r.getAttribute('fill')),
  folded: (document.getElementById('folded') || {dataset: {}}).dataset.count || null,
  unfolded: [...document.querySelectorAll('#notices li')].filter(
      li => li.id !== 'folded' && li.textContent.includes('no primitive yet')).length,
  playback: {status: document.getElementById('playback-status').textContent,
             bar: !document.getElementById('playback-progress').hidden,
             gif: !document.getElementById('playback-gif').hidden &&
                  document.getElementById('playback-gif').naturalWidth},
  next: document.getElementById('next').textContent,
  status: document.getElementById('status').textContent})"""


@contextlib.contextmanager
def headless_chromium():
    """Debian's headless Chromium on DEBUG_PORT with a blank page: the page's Page (DevTools protocol); the browser
    ends with the block."""
    profile = tempfile.mkdtemp(prefix="chromium-")
    browser = subprocess.Popen(["chromium", "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
                                f"--user-data-dir={profile}", f"--remote-debugging-port={DEBUG_PORT}",
                                "--window-size=1400,1000", "about:blank"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline, targets = time.time() + 30, []
        while time.time() < deadline:
            try:
                targets = json.load(urllib.request.urlopen(f"http://127.0.0.1:{DEBUG_PORT}/json/list", timeout=2))
                if any(t["type"] == "page" for t in targets):
                    break
            except OSError:
                time.sleep(0.2)
        page = Page(next(t for t in targets if t["type"] == "page")["webSocketDebuggerUrl"])
        page.call("Page.enable")
        yield page
    finally:
        browser.terminate()
        browser.wait(timeout=10)


class Page:
    def __init__(self, ws_url):
        self.ws = websocket.create_connection(ws_url, timeout=30, suppress_origin=True)
        self.next_id = 0

    def call(self, method, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            reply = json.loads(self.ws.recv())
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]

    def evaluate(self, expression):
        return self.call("Runtime.evaluate", expression=expression, returnByValue=True)["result"].get("value")

    def screenshot(self, path):
        data = self.call("Page.captureScreenshot", format="png")["data"]
        with open(path, "wb") as handle:
            handle.write(base64.b64decode(data))
        return path


CLICK = """(() => {
  const nodes = [...document.querySelectorAll('#tree g.node')].filter(g => g.id !== 'tree-node-0');
  const named = nodes.find(g => g.querySelectorAll('text').length > 3) || nodes.find(g => g.querySelector('ellipse'));
  named.dispatchEvent(new MouseEvent('click', {bubbles: true}));
  return named.id; })()"""


def _lines(stream, into):
    for line in stream:
        into.append(line)


def play_back(page, artifacts, history, lines, engine):
    """Waits for the session to linger, clicks a node, reads the playback until its GIF plays; screenshots."""
    deadline = time.time() + 240
    while not any("still at" in line for line in lines) and time.time() < deadline and engine.poll() is None:
        time.sleep(0.1)
        history.append(json.loads(page.evaluate(READ_PAGE)))
    time.sleep(1.0)  # the last drawings
    clicked = page.evaluate(CLICK)
    playback = []
    deadline = time.time() + 120
    while time.time() < deadline:
        seen = json.loads(page.evaluate(READ_PAGE))
        playback.append(seen["playback"])
        if seen["playback"]["gif"]:
            break
        time.sleep(0.1)
    time.sleep(1.0)
    shot = page.screenshot(os.path.join(artifacts, "live-view-playback.png"))
    return {"clicked": clicked, "playback": playback, "shot": shot}


def main():
    artifacts = sys.argv[1]
    kb = sys.argv[2] if len(sys.argv) > 2 else None
    os.makedirs(artifacts, exist_ok=True)
    engine = subprocess.Popen([sys.executable, "-m", "primctl.cli", "start", "--speed", "2", "--url", URL,
                               "--quiet", "--view-port", "8765"] + (["--kb", kb, "--linger"] if kb else []),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = engine.stdout.readline()
    match = re.search(r"live view: (http://127\.0\.0\.1:\d+/)", first)
    if not match:
        engine.kill()
        raise SystemExit(f"no live view address in {first!r}: {engine.stderr.read()}")
    page_url = match.group(1)
    history, shots, lines, clicked = [], [], [], None
    threading.Thread(target=_lines, args=(engine.stdout, lines), daemon=True).start()
    try:
        with headless_chromium() as page:
            page.call("Page.navigate", url=page_url)
            recognized_shot = named_shot = False
            while engine.poll() is None and not any("still at" in line for line in lines):
                time.sleep(0.1)
                value = page.evaluate(READ_PAGE)
                if not value:
                    continue
                seen = json.loads(value)
                seen["t"] = time.time()
                history.append(seen)
                if kb and not named_shot and seen["named"] and len(seen["timeline"]) >= 10:  # shown by its name
                    time.sleep(0.3)
                    shots.append(page.screenshot(os.path.join(artifacts, "live-view-named.png")))
                    named_shot = True
                if not recognized_shot and "recognized" in seen["notices"] and seen["next"]:
                    time.sleep(0.3)  # let the drawings that came with it arrive
                    shots.append(page.screenshot(os.path.join(artifacts, "live-view-recognized.png")))
                    recognized_shot = True
            time.sleep(1.0)
            final = json.loads(page.evaluate(READ_PAGE))
            history.append(final)
            shots.append(page.screenshot(os.path.join(artifacts, "live-view-end.png")))
            if kb:
                clicked = play_back(page, artifacts, history, lines, engine)
                engine.send_signal(signal.SIGINT)
    finally:
        if engine.poll() is None and not kb:
            engine.terminate()
    try:
        status = engine.wait(timeout=60)
    except subprocess.TimeoutExpired:
        engine.kill()
        status = engine.wait()
    print(json.dumps({"page": page_url, "history": history, "screenshots": shots, "exit": status,
                      "stdout": "".join(lines)[-2000:], "clicked": clicked}))


if __name__ == "__main__":
    main()
