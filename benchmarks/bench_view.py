"""Rendering rates of the views, and what the live view costs the live session.

    .venv/bin/python benchmarks/bench_view.py [--speed 2] [--no-session]

1. The skeleton (OSMesa, the shipped 54-DoF model, 480 x 360): frames per second drawn, with 2x supersampling
   (what `primctl show` and the live view use) and without, and with the PNG encoding the live view adds.
2. The tree and graph (GraphViz dot, SVG): milliseconds per drawing for the demo's size and for a 200-node tree.
3. A primitive played back in the live view (a primitive of 86_01, generated, drawn and written as a GIF): the
   drawing without supersampling (the live view's playback) against 2x, and the GIF with Pillow's fast octree
   (gif_bytes) against its default median cut, each a ratio to its reference in this process.
4. The live session (`primctl start` on 86_01 as virtual markers, in a private network namespace) with --no-view,
   with the view and no page open (it draws nothing then) and with a page open (its event stream read as a
   browser's): the engine's time per frame, frames lost, what was learned, the session's CPU time, and how many
   poses the view drew of those it was sent (it drops frames rather than lag). Needs root for the namespace.
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import tempfile
import threading
import time

URL = "udpm://239.255.76.67:7667?ttl=0"


def skeleton_rates(frames_to_draw: int = 120) -> dict:
    from primctl import data
    from primctl.kinematics.body import default_body, forward, motion_configurations
    from primctl.mocap import read_amc, read_asf
    from primctl.view.skeleton import SkeletonRenderer, jpeg_bytes, png_bytes

    body = default_body()
    motion = read_amc(data.recording("86_01"))
    frames, markers = forward(body, motion_configurations(motion, body, read_asf(data.CMU / "86.asf")))
    out = {}
    for label, supersample, with_markers, encode in (("2x supersampled", 2, False, False),
                                                     ("no supersampling", 1, False, False),
                                                     ("2x + markers", 2, True, False),
                                                     ("2x + markers + PNG", 2, True, "png"),
                                                     ("2x + markers + JPEG (live view)", 2, True, "jpeg")):
        renderer = SkeletonRenderer(body, 480, 360, supersample=supersample)
        renderer.render(frames[0])
        started = time.perf_counter()
        for k in range(frames_to_draw):
            i = (k * 17) % len(frames)
            picture = renderer.render(frames[i], markers[i] if with_markers else None, caption=f"frame {i}")
            if encode:
                (png_bytes if encode == "png" else jpeg_bytes)(picture)
        out[label] = frames_to_draw / (time.perf_counter() - started)
        renderer.close()
    return out


def playback_costs() -> dict:
    from primctl import data
    from primctl.config import Config
    from primctl.kinematics.body import default_body
    from primctl.pipeline.runs import learn_files
    from primctl.view.poses import node_poses
    from primctl.view.show import animate
    from primctl.view.skeleton import SkeletonRenderer, gif_bytes

    with tempfile.TemporaryDirectory() as folder:
        run, _, kb = learn_files([data.recording("86_01")], Config(), kb_path=os.path.join(folder, "kb.sqlite"),
                                 quiet=True)
        channels, rate = kb.meta("channels"), float(kb.meta("processing_rate"))
        kb.close()
    node = next(n for n in run.tree.nodes if n.id and not n.children)
    body = default_body()
    poses = node_poses(node, channels, rate, f"primitive {node.id}", body)
    out = {"frames": len(poses.link_frames)}
    for supersample in (2, 1):
        renderer = SkeletonRenderer(body, 480, 360, supersample=supersample)
        started = time.perf_counter()
        pictures, figures = animate(poses, body, renderer)
        out[f"draw {supersample}x s"] = time.perf_counter() - started
        renderer.close()
    for label, fast in (("GIF median cut s", False), ("GIF fast octree s", True)):
        started = time.perf_counter()
        out[label.replace(" s", " kB")] = len(gif_bytes(pictures, figures["rate"], fast=fast)) / 1e3
        out[label] = time.perf_counter() - started
    return out


def random_state(nodes: int, seed: int = 1):
    from primctl.view.graphs import LearnedState, NodeView

    rng = random.Random(seed)
    s = LearnedState()
    s.nodes[0] = NodeView(0, -1, [], 0, 5, 0)
    for i in range(1, nodes):
        parent = rng.choice([0] + list(range(max(1, i - 30), i)))
        s.nodes[i] = NodeView(i, parent, [], rng.randint(3, 20), rng.randint(0, 20), rng.randint(0, 40))
        s.nodes[parent].children.append(i)
    leaves = [n for n in s.nodes.values() if n.id and n.leaf]
    for _ in range(nodes * 2):
        a, b = rng.choice(leaves).id, rng.choice(leaves).id
        s.edges[(a, b)] = s.edges.get((a, b), 0) + rng.randint(1, 5)
    s.recognized = leaves[0].id
    return s


def graph_rates() -> dict:
    from primctl.view import graphs

    out = {}
    for nodes in (8, 30, 200):
        state = random_state(nodes)
        for what, dot in (("tree", graphs.tree_dot), ("graph", graphs.graph_dot)):
            runs = 5 if nodes > 50 else 20
            started = time.perf_counter()
            for _ in range(runs):
                graphs.render(dot(state), "svg")
            out[f"{what}, {nodes} nodes"] = 1e3 * (time.perf_counter() - started) / runs
    return out


def _page(url: str, stop) -> None:
    """Reads the live view's event stream until told to stop, as an open page does."""
    import urllib.request

    stream = urllib.request.urlopen(url + "events", timeout=30)
    while not stop.is_set() and stream.readline():
        pass


def session(speed: float, view: bool, page: bool = False) -> dict:
    from primctl import data
    from primctl.config import Config
    from primctl.kinematics.body import default_body
    from primctl.sources import MarkerOptions, Recording
    from primctl.live.controller import Console, run_session

    body = default_body()
    recording = Recording(data.recording("86_01"), MarkerOptions(virtual=True, noise_mm=1.0, seed=1), body=body)
    live_view, stop = None, threading.Event()
    if view:
        from primctl.view.live import LiveView
        live_view = LiveView(body, port=0)
        if page:
            threading.Thread(target=_page, args=(live_view.url, stop), daemon=True).start()
    started, cpu = time.perf_counter(), time.process_time()
    summary = run_session(URL, Config(), recording=recording, body=body, speed=speed, console=Console(quiet=True),
                          view=live_view)
    stop.set()
    result = {"wall_s": time.perf_counter() - started, "cpu_s": time.process_time() - cpu,
              "ms_per_frame": summary.mean_step_ms,
              "max_step_ms": summary.max_step_ms, "frames": summary.frames, "lost": summary.missing,
              "segments": summary.segments, "formed": summary.formed, "recognized": summary.recognized}
    if live_view is not None:
        result.update(live_view.rates())
        live_view.close()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--speed", type=float, default=2.0, help="replay speed of the live sessions")
    parser.add_argument("--no-session", action="store_true", help="only the rendering rates")
    parser.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inside:
        off, unwatched, on = session(args.speed, False), session(args.speed, True), session(args.speed, True, True)
        print(f"live session, 86_01 as 34 virtual markers at 120 Hz, {args.speed:g}x (IK + learning in primd):")
        for label, r in (("--no-view", off), ("view, no page", unwatched), ("view + page", on)):
            print(f"  {label:13s}: engine {r['ms_per_frame']:.3f} ms/frame (max {r['max_step_ms']:.1f}), "
                  f"{r['frames']} frames processed, {r['lost']} lost, {r['segments']} segments, "
                  f"{r['formed']} primitives formed, {r['recognized']} recognitions; the controller's "
                  f"CPU {r['cpu_s']:.1f} s in {r['wall_s']:.1f} s")
        print(f"  the controller's CPU time with the view and no page / --no-view: "
              f"{unwatched['cpu_s'] / off['cpu_s']:.2f}; with a page / --no-view: {on['cpu_s'] / off['cpu_s']:.2f}; "
              f"poses drawn with no page: {unwatched['frames_drawn']}")
        print(f"  engine time per frame with the view / without: {on['ms_per_frame'] / off['ms_per_frame']:.2f}; "
              f"same primitives formed: {on['formed'] == off['formed']}, same recognitions: "
              f"{on['recognized'] == off['recognized']}")
        print(f"  the view drew {on['frames_drawn']} of {on['frames_in']} poses sent "
              f"({on['frames_drawn'] / max(on['wall_s'], 1e-9):.1f} per second of session, {on['skeleton_ms']:.1f} ms "
              f"each incl. FK and JPEG) and the tree + graph {on['graph_draws']} times ({on['graph_ms']:.0f} ms each)")
        return
    print("skeleton, 480 x 360, shipped model (frames per second, one core):")
    for label, fps in skeleton_rates().items():
        print(f"  {label:32s} {fps:6.1f} fps")
    print("tree and graph, GraphViz dot to SVG (ms per drawing):")
    for label, ms in graph_rates().items():
        print(f"  {label:32s} {ms:6.1f} ms")
    costs = playback_costs()
    print(f"a primitive played back ({costs['frames']} frames, 480 x 360):")
    print(f"  drawn without supersampling {costs['draw 1x s']:.2f} s, 2x {costs['draw 2x s']:.2f} s "
          f"(ratio {costs['draw 1x s'] / costs['draw 2x s']:.2f})")
    print(f"  GIF by fast octree {costs['GIF fast octree s']:.2f} s ({costs['GIF fast octree kB']:.0f} kB), median cut "
          f"{costs['GIF median cut s']:.2f} s ({costs['GIF median cut kB']:.0f} kB) (ratio "
          f"{costs['GIF fast octree s'] / costs['GIF median cut s']:.2f})")
    if args.no_session:
        return
    if os.geteuid() != 0:
        print("live session: skipped (needs root for a private network namespace)")
        return
    sys.stdout.flush()
    command = [sys.executable, os.path.abspath(__file__), "--inside", "--speed", str(args.speed)]
    from primctl.live.netns import in_namespace
    sys.exit(subprocess.call(in_namespace(command)))


if __name__ == "__main__":
    main()
