"""What the demonstrator is told while learning, on the bundled recordings: recognition at segment end, how
soon decisions come, the tree's stability over repeated passes and its dependence on the order of the input.

    .venv/bin/python benchmarks/learning_quality.py [--set tree.accept_factor=0.7 ...] [--quick] [--noisy]
        [--tempo] [--recordings A.amc B.amc ... --labels LABELS... [--frame-rate HZ]]

--recordings measures other labelled recordings instead of the bundled ones (in the order given: AMC files at
--frame-rate, default 120 Hz, CMU's, or BVH files at theirs, all of one rate; --labels names their label files,
in either format `primctl eval` reads, a recording's labels found by its file name as there): the three orders
are then the given one, its reverse, and the second half interleaved with the first (for the bundled four:
13_29, 86_01, 13_30, 86_09).

- One pass in the default order: recognition rate and precision (evaluation/recognition.py), decision latency
  (median, p95), final V-measure and types learned.
- Three orders of the four recordings (default, reversed, interleaved): final V-measure and types learned of
  each, mean and spread, and how many known-type segments were told while they went on (within 1 s, and the
  median over all of them; so too over the three passes).
- Three passes over the recordings in the default order, one tree: nodes after pass 1 and pass 3,
  recognition in pass 3 (every segment of pass 3 is of a type seen before), final V-measure after pass 1 and 3;
  then the same with each pass's angles given noise of their own (0.5 degrees, seeds 11, 12, 13): passes of the
  same recordings repeat them frame for frame, which a demonstrator never does.
- --noisy: the three orders again on the recordings with seeded noise on every angle (0.5 degrees, seeds 1 and
  2), nine runs in all with the clean ones: recognition, V-measure and types learned, mean and worst, and the
  known-type segments told within 1 s of their start (mean, worst; in how many runs the median over all of them
  is within 1 s) with the new motions told a known one, for settings that do not depend on one exact input.
- --tempo: the recordings learned in the default order, then again played slower and faster (each resampled to
  1.25 and 0.8 times its duration, its labels with it), each tempo a second pass of its own tree: recognition
  in the second pass (every segment of it of a type seen before), its precision, its segments against the
  first pass's, and the nodes it adds. A demonstrator never repeats at one tempo.
- Separability of the segment distance (default order): how many later segments of a known type have an
  earlier segment of their type within x times the group cutoff (tightness x the root's median distance, at the
  end of the pass), against how many first segments of a type have any earlier segment that close. A rule that
  recognizes a segment by a neighbour within x recognizes at most the first share and takes the second share of
  new motions for known ones: the limit of recognition at segment end with this distance.
--quick leaves out the orders and the passes.
"""

from __future__ import annotations

import argparse
import ast
import copy
import dataclasses
import time

import numpy as np

from primctl import data
from primctl.config import Config, ConfigError, config_from_dict
from primctl.evaluation.evaluate import evaluate_learning, load_truths
from primctl.evaluation.labels import recording_name
from primctl.evaluation.recognition import (KNOWN_AFTER, decision_latency, in_progress_latency,
                                            prediction_accuracy, recognition_score, segment_types)
from primctl.kb.reports import report_segment
from primctl.kb.store import check_stream_fits
from primctl.mocap import read_amc, read_motion
from primctl.pipeline.learning import LearningRun
from primctl.pipeline.segmentation import processed_rate, segmenter_settings, stream_rotation_orders



def orders_of(names: list[str]) -> dict[str, list[str]]:
    """The three orders of a list of recordings: as given, reversed, and its second half interleaved with the
    first (the second half's first recording first)."""
    half = len(names) // 2
    first, second = names[:half], names[half:]
    interleaved = [name for pair in zip(second, first) for name in pair] + second[len(first):]
    return {"default": list(names), "reversed": names[::-1], "interleaved": interleaved}


ORDERS = orders_of(data.DEMO_RECORDINGS)


class Session:
    """One tree fed recordings one after another; the segments of each pass kept apart."""

    def __init__(self, config: Config, motions: dict):
        self.run = LearningRun(config)
        self.motions = motions
        self.frame_rate = next(iter(motions.values())).frame_rate  # one rate: recordings_of reads them so
        self.passes: list[list[tuple[str, int, int]]] = []  # per pass: (recording, first, end) segment ranges

    def learn_pass(self, order: list[str]) -> None:
        spans = []
        for name in order:
            first = len(self.run.segments)
            self.run.learn(self.motions[name], name)
            spans.append((name, first, len(self.run.segments)))
        self.passes.append(spans)

    def segments(self, passes=None) -> list[dict]:
        out = []
        for spans in (self.passes if passes is None else [self.passes[p] for p in passes]):
            for name, first, end in spans:
                out += [dict(report_segment(s), recording=name) for s in self.run.segments[first:end]]
        return out

    def nodes(self) -> int:
        return len(self.run.tree.nodes)


def evaluated(segments: list[dict], truths, nodes: int, frame_rate: float):
    by_recording: dict[str, list[dict]] = {}
    for s in segments:
        by_recording.setdefault(s["recording"], []).append(s)
    return evaluate_learning(by_recording, truths, frame_rate, node_count=nodes)


def told_while_moving(session: Session, truths) -> str:
    """The in-progress measure of all of a session's segments, short: told before their end, within 1 s, and the
    median over all known-type segments (one never told counted as never)."""
    parents = {n.id: n.parent for n in session.run.tree.nodes}
    got = in_progress_latency(session.segments(), truths, session.frame_rate, parents)
    median = got.median_of_all()
    return (f"told while moving {got.told} of {got.eligible}, {got.within(1.0)} within 1 s, median over all "
            f"{'never' if median == float('inf') else f'{median:.2f} s'}")


def final_labelling(segments: list[dict], truths, session: Session):
    return evaluated(segments, truths, session.nodes(), session.frame_rate).total[1]


def configured(settings: list[str]) -> Config:
    tables: dict[str, dict] = {}
    for item in settings:
        key, _, value = item.partition("=")
        table, _, field = key.partition(".")
        if not field or not value:
            raise SystemExit(f"--set takes TABLE.FIELD=VALUE, got {item!r}")
        try:
            tables.setdefault(table, {})[field] = ast.literal_eval(value)  # numbers and lists
        except (ValueError, SyntaxError):
            raise SystemExit(f"--set {item}: {value!r} is not a number or a list") from None
    try:
        return config_from_dict(tables, "--set")
    except ConfigError as error:
        raise SystemExit(str(error))


def with_noise(motions: dict, degrees: float, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    out = {}
    for name, motion in motions.items():
        out[name] = copy.copy(motion)
        out[name].frames = motion.frames + rng.normal(0.0, degrees, motion.frames.shape)
    return out


def separability(session: Session, truths, config: Config) -> str:
    """Known segments with a same-type earlier segment within x x cutoff, and first segments of a type with any
    earlier segment within it (x = 0.3, 0.5, 0.7), by the tree's own distance between kept segments."""
    tree = session.run.tree
    kept = {e.segment: e for n in tree.nodes for e in list(n.members) + list(n.pool)}
    records = [r for r in session.run.segments if r.learned and r.number in kept]
    kinds = segment_types([dict(report_segment(r), recording=r.source) for r in records], truths)
    history = tree.nodes[0].distance_history
    cutoff = config.tree.tightness * float(np.median(history)) if len(history) else float("nan")
    seen: dict = {}
    first, known = [], []
    for k, (record, kind) in enumerate(zip(records, kinds)):
        if kind is None:
            continue
        seen[kind] = seen.get(kind, 0) + 1
        earlier = [(records[j], kinds[j]) for j in range(k) if kinds[j] is not None]
        if not earlier:
            continue
        to = {id(r): tree.distance_between(kept[record.number], kept[r.number]) / cutoff for r, _ in earlier}
        if seen[kind] == 1:
            first.append(min(to.values()))
        elif seen[kind] > KNOWN_AFTER:
            known.append(min(to[id(r)] for r, t in earlier if t == kind))
    first, known = np.array(first), np.array(known)
    parts = [f"within {x:g}: {np.mean(known < x):.2f} of {len(known)} known vs {np.mean(first < x):.2f} of "
             f"{len(first)} new" for x in (0.3, 0.5, 0.7)]
    return "separability (nearest earlier segment / group cutoff): " + "; ".join(parts)


PASS_NOISE_DEGREES = 0.5
PASS_NOISE_SEEDS = (11, 12, 13)


def three_passes(config: Config, passes: list[dict], truths, order: list[str]) -> Session:
    """One tree fed the recordings in `order` once per element of `passes` (each the recordings of that pass, by
    name); prints the nodes after the first and the last pass, the last pass's recognition and the final
    V-measure after the first and the last; returns the session."""
    session = Session(config, passes[0])
    session.learn_pass(order)
    nodes_one = session.nodes()
    v_one = evaluated(copy.deepcopy(session.segments([0])), truths, nodes_one, session.frame_rate).total[1].v_measure
    for motions in passes[1:]:
        session.motions = motions
        session.learn_pass(order)
    everything = session.segments()
    last = len(session.segments([len(passes) - 1]))
    final = recognition_score(everything, truths, counted=slice(len(everything) - last, None))
    v_last = final_labelling(session.segments([len(passes) - 1]), truths, session).v_measure
    print(f"  nodes after pass 1: {nodes_one}, after pass {len(passes)}: {session.nodes()} "
          f"(x{session.nodes() / nodes_one:.2f})")
    print(f"  pass {len(passes)}: {final.text()}")
    print(f"  final V-measure after pass 1 {v_one:.2f}, after pass {len(passes)} {v_last:.2f}", flush=True)
    return session


def at_tempo(motions: dict, truths: dict, factor: float) -> tuple[dict, dict]:
    """The recordings played `factor` times as long (resampled linearly, angles unwrapped first; one frame rate
    still) and their labels stretched with them, each named `<name> x<factor>`."""
    played, labels = {}, {}
    for name, motion in motions.items():
        n = len(motion.frames)
        frames = np.unwrap(motion.frames, period=360.0, axis=0)  # (every channel is an angle in degrees or a place
        taken = np.arange(int((n - 1) * factor) + 1) / factor     # that does not wrap: unwrapping leaves it)
        key = f"{name} x{factor:g}"
        played[key] = copy.copy(motion)
        played[key].frames = np.stack([np.interp(taken, np.arange(n), frames[:, c]) for c in range(frames.shape[1])],
                                      axis=1)
        truth = truths[name]
        labels[key] = dataclasses.replace(truth, recording=key, frame_count=len(taken),
                                          starts=np.round(truth.starts * factor).astype(int),
                                          boundary_windows=np.round(truth.boundary_windows * factor).astype(int))
    return played, labels


def tempo_runs(config: Config, motions: dict, truths, orders: dict) -> None:
    print("another tempo: a second pass, the recordings played slower and faster (default order)")
    for factor in (1.25, 0.8):
        played, labels = at_tempo(motions, truths, factor)
        session = Session(config, {**motions, **played})
        session.learn_pass(orders["default"])
        first, nodes = len(session.segments([0])), session.nodes()
        session.learn_pass([f"{name} x{factor:g}" for name in orders["default"]])
        everything = session.segments()
        score = recognition_score(everything, {**truths, **labels}, counted=slice(first, None))
        print(f"  x{factor:g} the duration: {score.text()}; {len(everything) - first} segments (the first pass "
              f"{first}); nodes {nodes} -> {session.nodes()} (x{session.nodes() / nodes:.2f})", flush=True)


def noisy_runs(config: Config, motions: dict, truths, orders: dict) -> None:
    print("three orders, clean and with 0.5 degree noise (seeds 1, 2)")
    rows, moving = [], []
    for variant in (motions, with_noise(motions, 0.5, 1), with_noise(motions, 0.5, 2)):
        for order in orders.values():
            session = Session(config, variant)
            session.learn_pass(order)
            score = recognition_score(session.segments(), truths)
            got = final_labelling(session.segments(), truths, session)
            rows.append((score.rate, score.precision, got.v_measure, len(got.types_learned)))
            parents = {n.id: n.parent for n in session.run.tree.nodes}
            told = in_progress_latency(session.segments(), truths, session.frame_rate, parents)
            moving.append((told.within(1.0), told.eligible, told.median_of_all(), told.new_forced, told.new))
    r, m = np.array(rows), np.array(moving, dtype=float)
    print(f"  recognition {r[:, 0].mean():.2f} (worst {r[:, 0].min():.2f}) at precision {r[:, 1].mean():.2f} "
          f"(worst {r[:, 1].min():.2f}); V {r[:, 2].mean():.3f} (worst {r[:, 2].min():.2f}); types "
          f"{r[:, 3].mean():.1f} (worst {r[:, 3].min():.0f}); {len(rows)} runs", flush=True)
    print(f"  told while moving within 1 s of their start {m[:, 0].mean():.1f} of {m[:, 1].mean():.0f} (worst "
          f"{m[:, 0].min():.0f}); median over all within 1 s in {int((m[:, 2] <= 1.0).sum())} of {len(m)} runs; "
          f"new motions told a known one {m[:, 3].mean():.1f} of {m[:, 4].mean():.0f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--set", action="append", default=[], metavar="TABLE.FIELD=VALUE",
                        help="a setting for every run, e.g. tree.accept_factor=0.7 (repeatable)")
    parser.add_argument("--quick", action="store_true",
                        help="the one pass in the default order alone (no other orders, no passes, no --noisy, "
                             "no --tempo)")
    parser.add_argument("--noisy", action="store_true", help="also nine runs with seeded noise on the angles")
    parser.add_argument("--tempo", action="store_true",
                        help="also a second pass of the recordings played 1.25 and 0.8 times as long")
    parser.add_argument("--recordings", nargs="+", metavar="REC",
                        help="other labelled recordings, in this order: AMC files (at --frame-rate) or BVH files (at "
                             "their own rate), all of one rate")
    parser.add_argument("--labels", nargs="+", metavar="FILE",
                        help="their label files (with --recordings), in either format primctl eval reads")
    parser.add_argument("--frame-rate", type=float, default=120.0,
                        help="of the AMC files of --recordings (default 120, CMU's; a BVH file says its own)")
    args = parser.parse_args()
    if bool(args.recordings) != bool(args.labels):
        parser.error("--recordings and --labels go together")
    if not 1.0 <= args.frame_rate <= 10000.0:
        parser.error(f"--frame-rate {args.frame_rate:g}: a rate from 1 to 10000 Hz")
    try:
        run(args, configured(args.set))
    except ConfigError as error:  # a setting only a recording can check (a joint to leave out it does not have)
        raise SystemExit(f"--set: {error}") from None


def stream_of(motion, config: Config) -> tuple[list[str], float, float, dict | None]:
    """What a knowledge base records of a recording (kept channels, radians per unit, processed rate, its joints'
    rotation orders), as learn checks it: recordings that do not share it cannot share one tree."""
    settings = segmenter_settings(motion, config)
    channels = [motion.channel_names[k] for k in settings.channels]
    return (channels, config.input.angle_scale, processed_rate(motion.frame_rate, settings),
            stream_rotation_orders(motion, channels))


def recordings_of(args, config: Config) -> tuple[dict, dict, dict]:
    """(motions by name, truths by name, the three orders): the bundled recordings, or --recordings with
    --labels. SystemExit naming the file for one that cannot be read, has no labels or does not share the first
    one's channels (another subject's skeleton) or rate."""
    if not args.recordings:
        return ({name: read_amc(data.recording(name)) for name in data.DEMO_RECORDINGS},
                load_truths(data.label_files()), ORDERS)
    try:
        truths = load_truths(args.labels)
    except (OSError, ValueError) as error:
        raise SystemExit(f"--labels: {error}") from None
    motions = {}
    for path in args.recordings:
        name = recording_name(path)
        if name in motions:
            raise SystemExit(f"--recordings: {path}: a second recording named {name}")
        if name not in truths:
            raise SystemExit(f"--recordings: {path}: no labels for {name} in --labels (they label "
                             f"{', '.join(sorted(truths)) or 'nothing'})")
        try:
            motions[name] = read_motion(path, frame_rate=args.frame_rate)  # (a BVH file says its own)
            if len(motions) > 1:
                check_stream_fits(f"{args.recordings[0]}: one tree would hold primitives",
                                  stream_of(motions[recording_name(args.recordings[0])], config), path,
                                  *stream_of(motions[name], config),
                                  refusal="the two cannot be measured together")
        except ConfigError:
            raise  # (a setting the recording shows wrong: main says it as --set's)
        except (OSError, ValueError) as error:
            raise SystemExit(f"--recordings: {error}") from None
    rates = {name: motion.frame_rate for name, motion in motions.items()}
    if len(set(rates.values())) > 1:  # (the latencies are in seconds of one rate)
        raise SystemExit("--recordings: recordings of different frame rates (" + ", ".join(
            f"{name} {rate:g} Hz" for name, rate in rates.items()) + "): measure those of one rate together")
    return motions, truths, orders_of(list(motions))


def run(args, config: Config) -> None:
    motions, truths, orders = recordings_of(args, config)
    started = time.perf_counter()

    one = Session(config, motions)
    one.learn_pass(orders["default"])
    segments = one.segments()
    score = recognition_score(segments, truths)
    boundaries, labelling = evaluated(segments, truths, one.nodes(), one.frame_rate).total
    print(f"one pass, default order ({', '.join(orders['default'])}, {one.frame_rate:g} Hz)")
    print(f"  {score.text()}")
    print(f"  {score.misses_text()}")
    print(f"  {decision_latency(segments, one.frame_rate).text('decision latency')}")
    parents = {n.id: n.parent for n in one.run.tree.nodes}
    print(f"  {in_progress_latency(segments, truths, one.frame_rate, parents).text()}")
    print(f"  {prediction_accuracy(segments).text()}")
    print(f"  boundaries: recall {boundaries.recall:.2f}, precision {boundaries.precision:.2f} "
          f"({boundaries.predicted} predicted)")
    print(f"  final V-measure {labelling.v_measure:.2f}, types learned {len(labelling.types_learned)} of "
          f"{len(labelling.types)}, {one.nodes()} nodes", flush=True)
    print(f"  {separability(one, truths, config)}", flush=True)
    if args.quick:
        print(f"({time.perf_counter() - started:.1f} s)")
        return

    print("three orders")
    vs, types = [], []
    for name, order in orders.items():
        session = Session(config, motions)
        session.learn_pass(order)
        got = final_labelling(session.segments(), truths, session)
        vs.append(got.v_measure)
        types.append(len(got.types_learned))
        print(f"  {name:<12} V {got.v_measure:.2f}, types {len(got.types_learned)} of {len(got.types)}, "
              f"{session.nodes()} nodes, {recognition_score(session.segments(), truths).text()}; "
              f"{told_while_moving(session, truths)}", flush=True)
        print(f"  {'':<12} {prediction_accuracy(session.segments()).text()}")
    print(f"  V mean {sum(vs) / len(vs):.2f}, spread {max(vs) - min(vs):.2f}; types min {min(types)}, "
          f"max {max(types)}")

    print("three passes, default order")
    session = three_passes(config, [motions] * 3, truths, orders["default"])
    everything = session.segments()
    print(f"  over the three passes: {told_while_moving(session, truths)}")
    print(f"  over the three passes: {prediction_accuracy(everything).text()}")
    print(f"three passes, default order, each pass with noise of its own ({PASS_NOISE_DEGREES} degrees, seeds "
          f"{', '.join(map(str, PASS_NOISE_SEEDS))}: a demonstrator never repeats a motion exactly)")
    three_passes(config, [with_noise(motions, PASS_NOISE_DEGREES, seed) for seed in PASS_NOISE_SEEDS], truths,
                 orders["default"])
    if args.noisy:
        noisy_runs(config, motions, truths, orders)
    if args.tempo:
        tempo_runs(config, motions, truths, orders)
    print(f"({time.perf_counter() - started:.1f} s)")


if __name__ == "__main__":
    main()
