"""Retargeting the bundled CMU recordings to each supported robot, on one core, and learning on each.

    .venv/bin/python benchmarks/bench_retarget.py [--robots talos,g1] [--no-learning]

Per robot, over the four demo recordings (16,430 frames at 120 Hz: walking, jumping, punching, kicking,
clapping, two exercise routines): frames per second of the core's Retargeter alone (the human model's forward
kinematics included, the recording's reading and the human configurations not), LM iterations per frame,
key-body position error after scaling (distance of each robot key body to its scaled human target; median,
p95), joint values outside position limits, frame-to-frame steps beyond velocity limits, floor penetration (the
deepest sole point below the floor) and planted-foot sliding (per contact, how far the robot foot moved while
planted; mean, max). Then `primctl learn --robot R` for each robot against the human model on the same
recordings, in three orders, with a segment's mirror image (the robot's: its URDF's geometry) and without: V-measure,
motion types learned, recognition (evaluation/ as primctl eval computes them).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from learning_quality import ORDERS
from primctl import data
from primctl.config import Config
from primctl.evaluation.evaluate import evaluate_learning, load_truths
from primctl.evaluation.recognition import recognition_score
from primctl.kb.reports import report_segment
from primctl.kinematics.retargeting import RobotMotion, quality, retarget_configurations
from primctl.kinematics.robots import KNOWN_ROBOTS, load_robot
from primctl.mocap import read_amc
from primctl.pipeline.learning import LearningRun
from primctl.pipeline.retarget import human_motion, learned_joints, retarget_settings
from primctl.sources import MarkerOptions, Recording

FRAME_RATE = 120.0


def pooled(motions: list[RobotMotion]):
    """One quality over several recordings: counts added, errors pooled, the worst penetration."""
    checks = [quality(m) for m in motions]
    errors = np.concatenate([m.position_errors.ravel() for m in motions])
    slides = [(c.sliding_mean, c.planted_intervals, c.sliding_max) for c in checks]
    contacts = sum(n for _, n, _ in slides)
    return {
        "frames": sum(c.frames for c in checks),
        "position": sum(c.position_violations for c in checks),
        "velocity": sum(c.velocity_violations for c in checks),
        "penetration": max(c.floor_penetration for c in checks),
        "slide_mean": sum(mean * n for mean, n, _ in slides) / max(contacts, 1),
        "slide_max": max(m for _, _, m in slides),
        "contacts": contacts,
        "median": float(np.median(errors)), "p95": float(np.percentile(errors, 95)),
    }


def bench_robot(name: str, humans: dict) -> tuple[dict, dict]:
    robot = load_robot(name)
    motions, elapsed, frames = [], 0.0, 0
    for recording, human in humans.items():
        settings = retarget_settings(Config(), human.frame_rate)
        retargeter = robot.retargeter(human.body.model, settings)
        started = time.perf_counter()
        motion = retarget_configurations(robot, human.body, human.configurations, human.frame_rate, settings,
                                         retargeter=retargeter)
        elapsed += time.perf_counter() - started
        frames += len(motion.joints)
        motions.append(motion)
    figures = pooled(motions)
    figures.update(rate=frames / elapsed, iterations=float(np.mean(np.concatenate([m.iterations for m in motions]))),
                   joints=len(robot.joint_names), active=len(learned_joints(robot)))
    return figures, {recording: m for recording, m in zip(humans, motions)}


def learning(robot, truths, recordings, motions: dict | None = None, mirror: int = 1) -> dict:
    """Learning the recordings in their order (primctl learn's LearningRun, default settings but tree.mirror):
    on the human model (robot None) or in `robot`'s joint space, from `motions` (recording -> RobotMotion). Its
    figures: V-measure, types learned and of how many, boundary recall and precision, groups, recognition."""
    config = Config()
    config.tree.mirror = mirror
    run = LearningRun(config)
    spans = []
    joints = learned_joints(robot) if robot else None
    for name in recordings:
        first = len(run.segments)
        if robot is None:
            run.learn(read_amc(data.recording(name)), name)
        else:
            motion = motions[name]
            run.learn_channels(motion.joints[:, joints], [robot.joint_names[j] for j in joints], motion.frame_rate,
                               name, robot=robot)
        spans.append((name, first, len(run.segments)))
    segments = [dict(report_segment(s), recording=name) for name, a, b in spans for s in run.segments[a:b]]
    by_recording: dict[str, list[dict]] = {}
    for s in segments:
        by_recording.setdefault(s["recording"], []).append(s)
    boundaries, labelling = evaluate_learning(by_recording, truths, FRAME_RATE, node_count=len(run.tree.nodes)).total
    return {"v": labelling.v_measure, "types": len(labelling.types_learned), "of": len(labelling.types),
            "recall": boundaries.recall, "precision": boundaries.precision, "groups": len(run.tree.nodes) - 1,
            "score": recognition_score(segments, truths)}


def learning_line(f: dict) -> str:
    return (f"V-measure {f['v']:.2f}, types learned {f['types']} of {f['of']}, boundary recall {f['recall']:.2f} / "
            f"precision {f['precision']:.2f}, {f['groups']} groups; {f['score'].text()}")


def learning_in_orders(robot, truths, motions) -> None:
    """The learning in the three orders of the recordings, with a segment's mirror image (a robot's: the
    mirror map of its joints, pipeline.segmentation.robot_mirror_map) and without (tree.mirror = 0): each run's
    figures, then the three orders together."""
    who = robot.name if robot else "human"
    for mirror in (1, 0):
        runs = []
        for order, recordings in ORDERS.items():  # (learning_quality.py's three orders)
            f = learning(robot, truths, recordings, motions, mirror)
            runs.append(f)
            print(f"  {who:<6} mirror {mirror} {order:<11} {learning_line(f)}", flush=True)
        eligible = sum(f["score"].eligible for f in runs)
        placed = sum(f["score"].recognized for f in runs)
        correct = sum(f["score"].correct for f in runs)
        print(f"  {who:<6} mirror {mirror} three orders: V mean {np.mean([f['v'] for f in runs]):.3f}, types "
              f"{sum(f['types'] for f in runs)} of {sum(f['of'] for f in runs)}, recognition "
              f"{correct / eligible:.2f} ({correct} of {eligible}), precision {correct / max(placed, 1):.2f} "
              f"({correct} of {placed})", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--robots", default=",".join(KNOWN_ROBOTS), help="robots to retarget to, comma-separated")
    parser.add_argument("--no-learning", action="store_true", help="leave out learning from the retargeted motion")
    parser.add_argument("--cpu", type=int, default=0, help="the one core to run on (default 0)")
    args = parser.parse_args()
    os.sched_setaffinity(0, {args.cpu})
    humans = {name: human_motion(Recording(data.recording(name), MarkerOptions())) for name in data.DEMO_RECORDINGS}
    total = sum(len(h.configurations.joints) for h in humans.values())
    print(f"retargeting {len(humans)} recordings ({total} frames at {FRAME_RATE:g} Hz) on core {args.cpu}")
    print(f"{'robot':<7} {'joints':>6} {'moved':>5} {'frames/s':>9} {'iter':>5} {'err med':>8} {'err p95':>8} "
          f"{'pos viol':>8} {'vel viol':>8} {'floor mm':>8} {'slide mm':>13} {'contacts':>8}")
    retargeted = {}
    for name in args.robots.split(","):
        f, retargeted[name] = bench_robot(name, humans)
        print(f"{name:<7} {f['joints']:>6} {f['active']:>5} {f['rate']:>9,.0f} {f['iterations']:>5.2f} "
              f"{1e3 * f['median']:>6.0f}mm {1e3 * f['p95']:>6.0f}mm {f['position']:>8} {f['velocity']:>8} "
              f"{1e3 * f['penetration']:>8.1f} {1e3 * f['slide_mean']:>5.1f} / {1e3 * f['slide_max']:>5.1f} "
              f"{f['contacts']:>8}", flush=True)
    print("(err: key-body position error after scaling; slide: planted-foot sliding, mean / max per contact)")
    if args.no_learning:
        return
    truths = load_truths(data.label_files())
    print("learning the four recordings (primctl learn, default settings) in three orders, with a segment's mirror "
          "image (tree.mirror 1, the default) and without (0): on the human model (CMU angles), then in each "
          "robot's joint space (--robot)")
    learning_in_orders(None, truths, None)
    for name, motions in retargeted.items():
        learning_in_orders(load_robot(name), truths, motions)


if __name__ == "__main__":
    main()
