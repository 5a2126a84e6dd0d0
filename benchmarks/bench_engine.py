"""The live engine on LCM: end-to-end latency and memory over a long stream.

    .venv/bin/python benchmarks/bench_engine.py [--minutes 60] [--speed 20]

Runs itself inside a private network namespace (UDP multicast never leaves it), starts the real primd and:
1. replays the bundled 86_01 as 34 virtual markers at 200 Hz (the paper's rate, resampled) in real time and
   measures marker frame published -> IK joint frame received, and segment decided -> segment event received
   (the frame that made a decision final, to the event's arrival), plus how long after a segment's end its
   decision came (in stream time);
2. feeds --minutes of joint-angle stream (the dev recordings looped) at --speed times real time and samples the
   engine's resident memory, which must not grow with the stream's length; counts the input frames the engine
   lost (sent, not learned from) and compares its tree's size with the same stream learned offline;
3. with --robot R: the walking and the exercise takes (86_01, 13_29) sent as joint frames at --robot-speed times
   real time to an engine learning on the human body and to one retargeting every frame to R in the engine and
   learning its joints (primctl start --robot): frames processed and lost, the engine's time per frame, the
   frame rate it could sustain (1 / that time) and the ratio robot / human.

PRIMCTL_PRIMD=path runs another primd (e.g. an older build, for a before/after comparison). Every LCM here asks for
the receive buffer primctl's do (live/receive_buffer.py); --kernel-buffer leaves the kernel's default (208 KB), for
a comparison.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time

from primctl.live import names as bus_names
from primctl.live.names import DEFAULT_PREFIX as PREFIX

URL = "udpm://239.255.76.67:7667?ttl=0"


def rss_mib(pid: int) -> float:
    with open(f"/proc/{pid}/status") as handle:
        for line in handle:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


EXTRA_CONFIG = []  # lines added to primd's configuration (--input-queue, --realtime-priority)
REALTIME = []  # the listener's --realtime-priority


def start_engine(settings, kind, body=None):
    from primctl.live.engine_config import engine_config_text
    from primctl.live.engine_process import EngineProcess

    engine = EngineProcess(engine_config_text(settings, kind, URL, body=body)
                           + "".join(f"{line}\n" for line in EXTRA_CONFIG))
    time.sleep(0.5)
    return engine


def latency():
    import lcm
    import numpy as np

    import primctl_msgs
    from primctl import data
    from primctl.config import Config
    from primctl.kinematics.body import Configurations, default_body, motion_configurations
    from primctl.kinematics.virtual import Imperfections, virtual_markers
    from primctl.pipeline.learning import learner_settings
    from primctl.live.replay import marker_message
    from primctl.mocap import read_amc, read_asf
    from primctl.pipeline.segmentation import ik_channel_names, settings_for_channels

    rate = 200.0
    body = default_body()
    motion = read_amc(data.recording("86_01"))
    c = motion_configurations(motion, body, read_asf(data.CMU / "86.asf"))
    # 120 fps -> 200 Hz by nearest frames (the markers then move as at 200 Hz capture)
    index = np.minimum((np.arange(int(len(motion) * rate / motion.frame_rate)) * motion.frame_rate / rate).astype(int),
                       len(motion) - 1)
    c = Configurations(c.base_positions[index], c.base_rotations[index], c.joints[index])
    stream = virtual_markers(body, c, rate, Imperfections(noise_mm=1.0, seed=1))
    config = Config()
    segmentation = settings_for_channels(ik_channel_names(body.joint_names), rate, config, 1.0, "markers")
    engine = start_engine(learner_settings(None, config, segmentation), "markers", body)
    bus = lcm.LCM(URL)
    # The replies are received by a process of their own, so that neither process waits for the other's GIL
    # (a listener thread beside the sender measured Python's 5 ms thread switch interval, not the engine);
    # both read CLOCK_MONOTONIC (time.perf_counter), so their times compare.
    received_path = tempfile.NamedTemporaryFile(suffix=".json", delete=False).name
    names = body.marker_names
    payloads = [marker_message(i, int(i * 1e6 / rate), names, stream.positions[i])
                for i in range(len(stream.positions))]
    until = time.perf_counter() + 2.0 + len(payloads) / rate + 2.0  # CLOCK_MONOTONIC, as the listener reads it
    listener = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--listen", received_path,
                                 "--until", repr(until)] + REALTIME + (["--kernel-buffer"] if "recv_buf_size" not in URL
                                                                       else []))
    time.sleep(2.0)
    sent = {}
    begin = time.perf_counter()
    for i, payload in enumerate(payloads):
        sent[i] = time.perf_counter()
        bus.publish(PREFIX + bus_names.MARKERS, payload)
        delay = begin + (i + 1) / rate - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    listener.wait()
    engine.terminate()
    with open(received_path) as handle:
        received = json.load(handle)
    os.unlink(received_path)
    joint_latency = [t - sent[f] for f, t in received["joints"] if f in sent]
    decision_latency = [t - sent[f] for f, t, _ in received["segments"] if f in sent]
    decision_delay = [(f - end) / rate for f, _, end in received["segments"] if f in sent]
    ms = lambda values, q: 1e3 * float(np.percentile(values, q)) if values else float("nan")
    return {"frames": len(stream.positions), "joint_frames": len(joint_latency),
            "joint_ms": [ms(joint_latency, 50), ms(joint_latency, 95), ms(joint_latency, 99), ms(joint_latency, 100)],
            "engine": received.get("status", {}),
            "over_2ms": sum(1 for v in joint_latency if v > 2e-3),
            "over_10ms": sum(1 for v in joint_latency if v > 1e-2),
            "segments": len(decision_latency), "decision_ms": [ms(decision_latency, 50), ms(decision_latency, 95),
                                                                ms(decision_latency, 100)],
            "decision_delay_s": [float(np.median(decision_delay)) if decision_delay else float("nan"),
                                 float(np.max(decision_delay)) if decision_delay else float("nan")]}


def listen(path: str, until: float) -> None:
    """The latency benchmark's receiver: the arrival time of every joint frame and segment event, until `until`
    (time.perf_counter)."""
    import lcm

    import primctl_msgs

    bus = lcm.LCM(URL)
    joints, segments = [], []

    def on_joints(channel, payload):
        now = time.perf_counter()
        joints.append((primctl_msgs.joint_frame_t.decode(payload).frame, now))

    def on_segment(channel, payload):
        now = time.perf_counter()
        m = primctl_msgs.segment_event_t.decode(payload)
        segments.append((m.decided_frame, now, m.end_frame))

    status = {}

    def on_status(channel, payload):
        try:
            m = primctl_msgs.engine_status_t.decode(payload)
        except Exception:  # another build's status type (PRIMCTL_PRIMD): its timings are not shown
            return
        status.update(mean_step_ms=m.mean_step_ms, max_step_ms=m.max_step_ms)

    bus.subscribe(PREFIX + bus_names.JOINTS, on_joints)
    bus.subscribe(PREFIX + bus_names.SEGMENT, on_segment)
    bus.subscribe(PREFIX + bus_names.STATUS, on_status)
    while time.perf_counter() < until:
        bus.handle_timeout(50)
    with open(path, "w") as handle:
        json.dump({"joints": joints, "segments": segments, "status": status}, handle)


def soak(minutes: float, speed: float):
    import lcm
    import numpy as np

    import primctl_msgs
    from primctl import data
    from primctl.config import Config
    from primctl.pipeline.learning import learner_settings
    from primctl.live.replay import joint_message
    from primctl.mocap import read_amc

    motions = [read_amc(data.recording(n)) for n in data.DEMO_RECORDINGS]
    names = motions[0].channel_names
    frames = np.vstack([m.frames for m in motions]) * np.pi / 180
    rate = 120.0
    engine = start_engine(learner_settings(motions[0], Config()), "joints")
    bus = lcm.LCM(URL)
    status = {"nodes": 0, "kept": 0, "lost": 0, "frames": 0, "unlearned": 0, "segments": 0}

    def on_status(channel, payload):
        m = primctl_msgs.engine_status_t.decode(payload)
        status.update(nodes=m.nodes, kept=m.kept_segments, lost=m.missing_frames, frames=m.frames,
                      unlearned=m.unlearned_segments, segments=m.segments)

    bus.subscribe(PREFIX + bus_names.STATUS, on_status)
    # The controller's own follower of the engine's state (primctl start's Persistence, saving nothing here):
    # in order, asking for lost messages again.
    from primctl.live.controller import Persistence
    from primctl.live.replay import command_message
    asked = [0]

    def ask(first):
        asked[0] += 1
        bus.publish(PREFIX + bus_names.COMMAND, command_message(bus_names.RESEND, str(first)))

    follower = Persistence(None, Config(), "soak", ask)
    bus.subscribe(PREFIX + bus_names.STATE,
                  lambda channel, payload: follower.state(primctl_msgs.state_t.decode(payload)))
    running = [True]
    listener = threading.Thread(target=lambda: [bus.handle_timeout(20) for _ in iter(lambda: running[0], False)],
                                daemon=True)
    listener.start()
    total = int(minutes * 60 * rate)
    samples = []

    def sample(minute):
        samples.append((minute, rss_mib(engine.pid), status["nodes"], status["kept"],
                        follower.reader.exemplars_held, status["lost"]))

    begin = time.perf_counter()
    for i in range(total):
        bus.publish(PREFIX + bus_names.JOINTS_IN, joint_message(i, int(i * 1e6 / rate), names, frames[i % len(frames)]))
        if i % int(rate * 60) == 0:
            sample(i / rate / 60)
        delay = begin + (i + 1) / (rate * speed) - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    time.sleep(1.5)
    bus.publish(PREFIX + bus_names.COMMAND, command_message(bus_names.PING))  # the counters as they are now
    time.sleep(0.5)
    sample(total / rate / 60)
    running[0] = False
    listener.join()
    engine.terminate()
    wall = time.perf_counter() - begin
    return {"stream_minutes": minutes, "wall_seconds": wall, "samples": samples, "sent": total,
            "learned_from": status["frames"], "segments": status["segments"], "unlearned": status["unlearned"],
            "states": {"followed": follower.sequence, "asked_again": asked[0]},
            "offline_nodes": offline_nodes(motions, frames, total, rate)}


def offline_nodes(motions, frames, total, rate):
    """The soak's stream learned offline (the Python bindings' Learner, no loss): tree nodes by stream minute."""
    import numpy as np

    from primctl import _core
    from primctl.config import Config
    from primctl.pipeline.learning import learner_settings

    learner = _core.Learner(learner_settings(motions[0], Config()))
    per_minute = int(rate * 60)
    nodes = {0: len(learner.tree.nodes)}
    for begin in range(0, total, per_minute):
        end = min(begin + per_minute, total)
        index = np.arange(begin, end) % len(frames)
        learner.run(np.ascontiguousarray(frames[index]))
        nodes[end / per_minute] = len(learner.tree.nodes)
    return nodes


def robot_throughput(robot_name: str, speed: float) -> list[dict]:
    """The same takes through an engine on the human body and one on the robot (section 3 of the docstring)."""
    import lcm
    import numpy as np

    import primctl_msgs
    from primctl import data
    from primctl.config import Config
    from primctl.kinematics.retargeting import quaternions
    from primctl.kinematics.robots import load_robot
    from primctl.live.controller import engine_settings, model_file
    from primctl.live.engine_config import engine_config_text
    from primctl.live.engine_process import EngineProcess
    from primctl.live.replay import command_message, joint_message
    from primctl.pipeline.retarget import human_motion, retarget_settings
    from primctl.sources import MarkerOptions, Recording

    config = Config()
    robot = load_robot(robot_name)
    takes = [Recording(data.recording(name), MarkerOptions()) for name in ("86_01", "13_29")]
    rate = takes[0].frame_rate
    results = []
    for on_robot in (False, True):
        payloads, frame = [], 0
        for take in takes:
            if on_robot:
                human = human_motion(take)
                c = human.configurations
                q = quaternions(c.base_rotations)
                payloads += [joint_message(frame + i, 0, human.body.joint_names, c.joints[i], 0, c.base_positions[i],
                                           q[i]) for i in range(len(c.joints))]
            else:
                values = take.motion.frames * config.input.angle_scale
                payloads += [joint_message(frame + i, 0, take.channel_names, values[i]) for i in range(len(values))]
            frame += take.frames
        settings, kind, body = engine_settings(takes[0], config, human.body if on_robot else None, rate,
                                               robot if on_robot else None)
        with tempfile.TemporaryDirectory() as folder:
            text = engine_config_text(settings, kind, URL, body=model_file(body, folder) if on_robot else None,
                                      robot=robot if on_robot else None,
                                      retarget=retarget_settings(config, rate) if on_robot else None)
            engine = EngineProcess(text + "".join(f"{line}\n" for line in EXTRA_CONFIG))
            time.sleep(0.5)
            bus = lcm.LCM(URL)
            last = {}
            bus.subscribe(PREFIX + bus_names.STATUS, lambda c, d: last.update(
                status=primctl_msgs.engine_status_t.decode(d)))
            running = [True]
            listener = threading.Thread(
                target=lambda: [bus.handle_timeout(20) for _ in iter(lambda: running[0], False)], daemon=True)
            listener.start()
            deadline = time.perf_counter() + 20.0  # its first status: it listens (a busy machine starts it slowly)
            while "status" not in last and time.perf_counter() < deadline:
                bus.publish(PREFIX + bus_names.COMMAND, command_message(bus_names.PING))
                time.sleep(0.2)
            begin = time.perf_counter()
            for i, payload in enumerate(payloads):
                bus.publish(PREFIX + bus_names.JOINTS_IN, payload)
                delay = begin + (i + 1) / (rate * speed) - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            wall = time.perf_counter() - begin
            time.sleep(1.0)
            bus.publish(PREFIX + bus_names.COMMAND, command_message(bus_names.PING))
            time.sleep(0.5)
            running[0] = False
            listener.join()
            engine.terminate()
        m = last["status"]
        results.append({"robot": m.robot or "(human body)", "sent": len(payloads), "frames": m.frames,
                        "lost": m.missing_frames, "rejected": m.rejected_frames, "segments": m.segments,
                        "mean_ms": m.mean_step_ms, "max_ms": m.max_step_ms, "wall": wall,
                        "unconverged": m.retarget_unconverged})
    return results


def print_robot(results, speed: float) -> None:
    print(f"robot: {results[0]['sent']} joint frames (86_01, 13_29) at {speed:g}x real time into an engine on the "
          f"human body and one retargeting to {results[1]['robot']}:")
    for r in results:
        print(f"  {r['robot']}: {r['frames']} processed, {r['lost']} lost, {r['rejected']} rejected, {r['segments']} "
              f"segments; engine {r['mean_ms']:.3f} ms per frame (max {r['max_ms']:.2f}), so at most "
              f"{1e3 / max(r['mean_ms'], 1e-9):,.0f} frames/s; sent in {r['wall']:.1f} s"
              + (f"; retargeting unconverged on {r['unconverged']} frames" if r is results[1] else ""))
    print(f"  time per frame, robot / human body: {results[1]['mean_ms'] / max(results[0]['mean_ms'], 1e-9):.2f}",
          flush=True)


def print_latency(result) -> None:
    print(f"latency, {result['frames']} marker frames at 200 Hz in real time (34 markers, IK + learning):")
    j, d = result["joint_ms"], result["decision_ms"]
    print(f"  marker frame -> joint frame: median {j[0]:.2f} ms, p95 {j[1]:.2f} ms, p99 {j[2]:.2f} ms, "
          f"max {j[3]:.2f} ms ({result['joint_frames']} frames came back; {result['over_2ms']} over 2 ms, "
          f"{result['over_10ms']} over 10 ms)")
    if result["engine"]:
        print(f"  the engine's own time per frame (decoding to segmentation, IK included): mean "
              f"{result['engine']['mean_step_ms']:.3f} ms, max {result['engine']['max_step_ms']:.2f} ms")
    print(f"  deciding frame -> segment event: median {d[0]:.2f} ms, p95 {d[1]:.2f} ms, max {d[2]:.2f} ms "
          f"({result['segments']} segments)")
    print(f"  a segment's decision came {result['decision_delay_s'][0]:.2f} s (median), at most "
          f"{result['decision_delay_s'][1]:.2f} s, after its end (stream time)", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--minutes", type=float, default=60.0, help="length of the soak stream")
    parser.add_argument("--speed", type=float, default=20.0, help="soak speed (times real time)")
    parser.add_argument("--input-queue", type=int, help="primd's lcm.input_queue (input messages LCM holds)")
    parser.add_argument("--realtime-priority", type=int, help="primd's realtime_priority (SCHED_FIFO, 1-99)")
    parser.add_argument("--robot", help="also compare an engine on this robot (talos, romeo, icub, g1) with one on "
                                        "the human body")
    parser.add_argument("--robot-speed", type=float, default=8.0, help="--robot: speed of the takes (times real time)")
    parser.add_argument("--skip-latency", action="store_true", help="the soak only")
    parser.add_argument("--skip-soak", action="store_true", help="the latency only")
    parser.add_argument("--kernel-buffer", action="store_true",
                        help="LCM's sockets with the kernel's default receive buffer, not primctl's")
    parser.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--listen", help=argparse.SUPPRESS)
    parser.add_argument("--until", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    global URL
    if not args.kernel_buffer:
        from primctl.live.receive_buffer import receiving_url
        URL = receiving_url(URL)
    if args.realtime_priority:
        # The sender and the listener at the engine's priority too: their own waits for a core are not the
        # engine's latency.
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.realtime_priority))
    if args.listen:
        listen(args.listen, args.until)
        return
    if args.input_queue is not None:
        EXTRA_CONFIG.append(f"lcm.input_queue = {args.input_queue}")
    if args.realtime_priority is not None:
        EXTRA_CONFIG.append(f"realtime_priority = {args.realtime_priority}")
        REALTIME.extend(["--realtime-priority", str(args.realtime_priority)])
    if not args.inside:
        command = [sys.executable, os.path.abspath(__file__), "--inside", "--minutes", str(args.minutes),
                   "--speed", str(args.speed)] + (["--skip-latency"] if args.skip_latency else []) + (
                   ["--skip-soak"] if args.skip_soak else []) + (
                   ["--kernel-buffer"] if args.kernel_buffer else []) + (
                   ["--input-queue", str(args.input_queue)] if args.input_queue is not None else []) + (
                   ["--realtime-priority", str(args.realtime_priority)]
                   if args.realtime_priority is not None else []) + (
                   ["--robot", args.robot, "--robot-speed", str(args.robot_speed)] if args.robot else [])
        from primctl.live.netns import in_namespace
        sys.exit(subprocess.call(in_namespace(command)))
    if args.robot:
        print_robot(robot_throughput(args.robot, args.robot_speed), args.robot_speed)
    if not args.skip_latency:
        print_latency(latency())
    if args.skip_soak:
        return
    s = soak(args.minutes, args.speed)
    print(f"soak: {s['stream_minutes']:g} minutes of 120 Hz joint stream at {args.speed:g}x in "
          f"{s['wall_seconds']:.0f} s;"
          " engine RSS by stream minute (nodes, segments the tree keeps, segments a controller following the"
          " state holds, input frames lost so far):")
    for minute, rss, nodes, kept, held, lost in s["samples"]:
        print(f"  {minute:5.0f} min: {rss:6.1f} MiB ({nodes} nodes, {kept} kept, {held} held, {lost} lost)")
    print(f"  state messages followed in order: {s['states']['followed']}; asked to send again "
          f"{s['states']['asked_again']} times")
    lost = s["sent"] - s["learned_from"]
    print(f"  input frames: {s['sent']:,} sent, {s['learned_from']:,} learned from, {lost:,} lost by the engine "
          f"({100.0 * lost / max(s['sent'], 1):.1f} %)")
    print(f"  segments learned: {s['segments']:,}; not learned because the learning thread was behind (queue full): "
          f"{s['unlearned']:,}")
    offline = s["offline_nodes"]
    print("  tree nodes, live soak vs the same stream offline (no loss), by stream minute: " + ", ".join(
        f"{minute:g}: {nodes} vs {offline.get(minute, float('nan'))}" for minute, _, nodes, *_ in s["samples"]))
    first = next((r for m, r, *_ in s["samples"] if m >= s["stream_minutes"] / 3), s["samples"][0][1])
    print(f"  RSS at the end / at a third of the stream: {s['samples'][-1][1] / first:.2f}")


if __name__ == "__main__":
    main()
