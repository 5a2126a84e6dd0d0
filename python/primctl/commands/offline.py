"""The offline commands: `segment`, `learn`, `eval` and `demo` (learn and evaluate the bundled recordings)."""

from __future__ import annotations

import os
import shlex
import sqlite3
import time

from primctl import __version__, data
from primctl.commands.common import command_line, progress, refuse_overwriting_inputs, refuse_unrecordable_names, \
    terminating_as_interrupted
from primctl.commands.errors import CommandError, InputError, Interrupted, ignore_further_interrupts
from primctl.commands.inputs import amc_frame_rate, marker_options, note_assumed_rate, option_inputs, \
    refuse_asf_without_amc, refuse_body_options_for_joint_files, refuse_up_axis_without_captures, \
    refuse_virtual_markers_of_markers
from primctl.config import load_config
from primctl.evaluation.baselines import KERNEL_CPD_PENALTY
from primctl.evaluation.evaluate import (evaluate_learning, evaluate_segmentations, learned_frames, load_truths,
                                        resolve_source, suggested_names)
from primctl.evaluation.labels import recording_name
from primctl.evaluation.recognition import summary_lines as recognition_summary
from primctl.kinematics.fitting import fit_lines, none_solved
from primctl.kinematics.robots import load_robot
from primctl.kb.store import KnowledgeBaseError, open_knowledge_base
from primctl.kb.reports import learning_report, read_report_segments, segmentation_report, write_report
from primctl.mocap import CMU_FRAME_RATE, read_motion
from primctl.mocap.errors import warn_input
from primctl.pipeline.runs import learn_files
from primctl.pipeline.segmentation import segment_motion
from primctl.printable import shown
from primctl.tomlfile import is_finite_number


def _saved_note(kb_path) -> str:
    """What an interrupted learning run left in its knowledge base (read without touching it)."""
    if not kb_path:
        return "nothing was saved (no --kb)"
    # Read as every reader reads it (a file name holding '#' or '?' cut short the URI this built by hand, and
    # said "nothing learned was saved yet" of a file that kept every finished segment).
    if not os.path.exists(kb_path):
        return f"{shown(kb_path)} is as it was before (nothing learned was saved yet)"
    try:
        kb = open_knowledge_base(kb_path)
        try:
            with kb.reading():
                count = kb.db.execute("SELECT COUNT(*) FROM segments").fetchone()[0]
        finally:
            kb.close()
    except (KnowledgeBaseError, sqlite3.Error) as error:
        return f"nothing learned could be read back from {shown(kb_path)} ({error})"
    return (f"{shown(kb_path)} keeps what was learned up to the last finished segment ({count} segments in all); "
            f"the segment in progress was not saved, and no report was written")


def _segment_files(paths, config, asf=None, frame_rate=None):
    """The segmentation of each recording, and the frame rate each was read at."""
    results, rates = [], []
    for index, path in enumerate(paths, start=1):
        started = time.perf_counter()
        motion = read_motion(path, skeleton=asf, frame_rate=frame_rate)
        result = segment_motion(motion, config)
        elapsed = time.perf_counter() - started
        progress(f"[{index}/{len(paths)}] {motion.name}: {len(motion)} frames -> {len(result.segments())} segments "
                 f"in {elapsed:.2f} s ({len(motion) / max(elapsed, 1e-9):,.0f} frames/s, "
                 f"sigma {result.kernel_width:.3f})")
        results.append(result)
        rates.append(motion.frame_rate)
    return results, rates


def cmd_segment(args) -> int:
    refuse_overwriting_inputs(option_inputs(args, [("recording", f) for f in args.files]), [("--report", args.report)])
    refuse_asf_without_amc(args, args.files)
    config = load_config(args.config)
    rate = amc_frame_rate(args, args.files)
    results, rates = _segment_files(args.files, config, asf=args.asf, frame_rate=rate)
    report = segmentation_report(results, [os.fspath(p) for p in args.files], rates)
    write_report(report, args.report)
    progress(f"wrote {args.report} ({len(report['segments'])} segments)")
    note_assumed_rate(args, args.files)
    return 0


def cmd_learn(args) -> int:
    refuse_virtual_markers_of_markers(args, args.files)
    refuse_body_options_for_joint_files(args, args.files)
    refuse_up_axis_without_captures(args, args.files)
    refuse_asf_without_amc(args, args.files)
    refuse_overwriting_inputs(option_inputs(args, [("recording", f) for f in args.files]),
                              [("--report", args.report), ("--kb", args.kb)])
    config = load_config(args.config)
    rate = amc_frame_rate(args, args.files)
    robot = load_robot(args.robot) if args.robot else None
    command = command_line("learn")
    markers = marker_options(args)
    started = time.perf_counter()
    if args.kb:
        refuse_unrecordable_names(args.files)
    try:
        with terminating_as_interrupted():
            run, segments, kb = learn_files(args.files, config, kb_path=args.kb, command=command, asf=args.asf,
                                            markers=markers, robot=robot, frame_rate=rate)
    except KeyboardInterrupt:
        ignore_further_interrupts()
        raise Interrupted(f"interrupted: {_saved_note(args.kb)}") from None
    elapsed = time.perf_counter() - started
    report = learning_report(run, segments, names=kb.names() if kb is not None else None)
    if args.report:
        write_report(report, args.report)
    frames = sum(s.end - s.start for s in segments)
    primitives = sum(1 for n in report["nodes"] if n["primitive"])
    groups = len(report["nodes"]) - 1 - primitives
    rate = frames / max(elapsed, 1e-9)
    progress(f"learned {len(segments)} segments ({frames} frames in {elapsed:.1f} s, {rate:,.0f} frames/s): "
             f"{primitives} primitives, {groups} groups, {len(report['edges'])} transitions"
             + (f"; saved in {args.kb}" if kb else "") + (f"; report {args.report}" if args.report else ""))
    note_assumed_rate(args, args.files)
    for source, fit in run.ik_fit.items():
        for line in fit_lines(os.path.basename(source), fit):
            progress(line)
        if none_solved(fit):
            progress(f"note: {os.path.basename(source)}: nothing was learned from it (its segments hold no frame)")
    for source, (invalid, total) in run.invalid_frames.items():
        if invalid:
            treated = {"skip": "left out", "hold": "held at the last whole frame"}[config.segmentation.invalid_frames]
            progress(f"note: {os.path.basename(source)}: {invalid} of its {total} frames have a value missing in a "
                     f"learned channel: {treated} (segmentation.invalid_frames = "
                     f"{config.segmentation.invalid_frames})")
    if kb is not None:
        kb.close()
    return 0


def _print_segment_table(predicted, truths, config, baselines, penalty, frame_rate):
    table = evaluate_segmentations(predicted, truths, config, frame_rate, baselines=baselines,
                                   kernel_cpd_penalty=penalty)
    print(f"boundary recall / precision (ground-truth windows widened by 0.5 s; {frame_rate:g} fps)")
    print(table.format(), flush=True)
    return table


def _node_parents(nodes) -> dict[int, int]:
    """node -> parent, of a report's nodes (those with an integer id and parent)."""
    return {n["id"]: n["parent"] for n in nodes
            if isinstance(n, dict) and isinstance(n.get("id"), int) and isinstance(n.get("parent"), int)}


# Labels whose frames are this share more or fewer than the take's are told they may count another rate's frames,
# where the rate they fit is within CAPTURE_RATE_MATCH of one that captures are made at (labels going on past the
# take's end by a segment fit no such rate).
LABELS_RATE_TOLERANCE = 0.1
CAPTURE_RATES = (24, 25, 30, 50, 60, 100, 120, 150, 180, 200, 240, 250, 300, 360, 400, 480, 500, 960, 1000)
CAPTURE_RATE_MATCH = 0.02


def _frame_count_note(name, truth, spans, where: str, take_rate, labels_rate) -> str | None:
    """The note where a recording's labels end elsewhere than its learned frames: which frames are scored, and
    where the two differ by more than LABELS_RATE_TOLERANCE, the rates they fit (the take's rate: its report's,
    --frame-rate, or None when neither says) and what to give for labels of another rate's frames."""
    labelled, learned = truth.frame_count, learned_frames(spans)
    if labelled == learned:
        return None
    given = f" (at --labels-rate {labels_rate:g} Hz: {labelled} at the take's rate)" if labels_rate else ""
    at = "" if take_rate is None else f" at {take_rate:g} Hz"
    if labelled > learned:
        note = (f"note: the labels of {name} go to frame {labelled}{given}, {where} has {learned} frames{at}: "
                f"scored over those")
    else:
        note = (f"note: the labels of {name} end at frame {labelled}{given}, {where} has {learned} frames{at}: "
                f"the rest is not scored")
    ratio = labelled / max(1, learned)
    if labels_rate or abs(ratio - 1) <= LABELS_RATE_TOLERANCE:
        return note
    if take_rate is None:
        return (f"{note}. The labels have {ratio:.3g} times the take's frames: if they count the frames of a "
                f"recording at another rate (the take's original), give the take's rate (--frame-rate HZ) and "
                f"theirs (--labels-rate HZ)")
    fits = take_rate * ratio
    usual = min(CAPTURE_RATES, key=lambda rate: abs(rate - fits))
    if abs(usual - fits) > CAPTURE_RATE_MATCH * usual:
        return note
    return (f"{note}. The labels' {labelled} frames fit the take's {learned / take_rate:.1f} s at {fits:.4g} Hz: "
            f"if they count the frames of a recording at {usual:g} Hz (the take's original), give it: "
            f"--labels-rate {usual:g}")


def _collect(reports, truths, need_nodes: bool = False, labels_rate: float | None = None,
             frame_rate: float | None = None):
    """The labelled runs of the reports' recordings: {row name: segments}, {row name: source file}, the node ids,
    the nodes' parents, and {row name: its labels}. A recording learned twice (again into one knowledge base, or
    two files of one name) is two rows, "86_01" and "86_01 (2)", each scored against the recording's labels.
    rates: {row name: (the frame rate its report says, or None), ...} in the 6th place. labels_rate: the rate the
    label files count frames at (--labels-rate), each recording's labels turned into its own frames (at the rate its
    report says, else `frame_rate`, else CMU's); None: they count the recording's own frames."""
    by_recording, sources, labels, node_ids, parents, rates = {}, {}, {}, set(), {}, {}
    read = {}  # (source, its segments) -> the report it was read from
    for report_path in reports:
        runs, whole = read_report_segments(report_path)
        node_ids |= {n["id"] for n in whole.get("nodes", []) if isinstance(n, dict) and "id" in n}
        said = whole.get("frame_rates") if isinstance(whole.get("frame_rates"), dict) else {}
        parents.update(_node_parents(whole.get("nodes", [])))
        for source, spans in runs:
            name = recording_name(source)
            if name not in truths:
                progress(f"note: no labels for {source} (labels know {', '.join(sorted(truths))}); skipped")
                continue
            key = tuple((s["start"], s["end"], s.get("node")) for s in spans)
            if (source, key) in read:
                progress(f"note: {shown(report_path)}'s run of {shown(source)} is the one {shown(read[source, key])} "
                         f"gave (the same segments): counted once")
                continue
            read[source, key] = report_path
            if need_nodes and not all("node" in s for s in spans):
                raise InputError(f"{shown(report_path)} has no nodes (written by primctl segment?): use 'primctl "
                                 f"eval segments'")
            row, again = name, 1
            while row in by_recording:
                again += 1
                row = f"{name} ({again})"
            rate = said.get(source)
            valid = is_finite_number(rate) and rate > 0
            rates[row] = (float(rate), f"{shown(source)} ({shown(report_path)})") if valid else None
            own = float(rate) if valid else frame_rate or CMU_FRAME_RATE
            truth = truths[name] if labels_rate is None else truths[name].counted_at(own / labels_rate)
            note = _frame_count_note(name, truth, spans, f"{shown(source)} in {shown(report_path)}",
                                     float(rate) if valid else frame_rate, labels_rate)
            if note:
                progress(note)
            by_recording[row], labels[row] = spans, truth
            sources[row] = resolve_source(source, report_path)
    if not by_recording:
        raise InputError(f"no recording of the reports has labels (the labels know {', '.join(sorted(truths))})")
    return by_recording, sources, node_ids, parents, labels, rates


def _scoring_rate(given, rates) -> float:
    """The frame rate the evaluation scores at: --frame-rate when given (a warning for each recording its report
    says is at another), else the one the reports say (InputError for two: one rate scores them all), else CMU's
    120 Hz with a note."""
    said = [rate for rate in rates.values() if rate is not None]
    if given is not None:
        for rate, where in said:
            if abs(rate - given) > 1e-9 * given:
                warn_input(where, None, f"learned at {rate:g} Hz (its report says), scored at --frame-rate "
                                        f"{given:g} as asked")
        return given
    distinct = sorted({rate for rate, _ in said})
    if len(distinct) > 1:
        at = "; ".join(f"{where} at {rate:g} Hz" for rate, where in said)
        raise InputError(f"the reports' recordings are at {' and '.join(f'{r:g} Hz' for r in distinct)} ({at}): "
                         f"one evaluation scores at one rate; evaluate them apart (or give --frame-rate)")
    if distinct:
        return distinct[0]
    progress(f"note: the reports do not say their recordings' frame rate: scored at {CMU_FRAME_RATE:g} Hz, CMU's "
             f"(--frame-rate for another)")
    return CMU_FRAME_RATE


def cmd_eval_segments(args) -> int:
    by_recording, sources, _, _, truths, rates = _collect(args.reports, load_truths(args.labels),
                                                          labels_rate=args.labels_rate, frame_rate=args.frame_rate)
    rate = _scoring_rate(args.frame_rate, rates)
    predicted = {name: (sources[name], [s["start"] for s in spans[1:]]) for name, spans in by_recording.items()}
    penalty = KERNEL_CPD_PENALTY if args.kernel_cpd_penalty is None else args.kernel_cpd_penalty
    _print_segment_table(predicted, truths, load_config(args.config), not args.no_baselines, penalty, rate)
    return 0


def cmd_eval_primitives(args) -> int:
    if args.apply_names and not args.kb:
        raise CommandError("eval --apply-names needs --kb KB: the knowledge base the reports were learned into")
    if args.apply_names and not os.path.exists(args.kb):
        raise KnowledgeBaseError(f"{shown(args.kb)}: no such knowledge base")
    by_recording, sources, node_ids, parents, truths, rates = _collect(args.reports, load_truths(args.labels),
                                                                       need_nodes=True, labels_rate=args.labels_rate,
                                                                       frame_rate=args.frame_rate)
    rate = _scoring_rate(args.frame_rate, rates)
    evaluation = evaluate_learning(by_recording, truths, rate, node_count=max(1, len(node_ids)))
    print(f"learned primitives against labels (frames labelled by the tree node of their segment; {len(node_ids)} "
          f"nodes; baseline: fixed {2:g} s segments, random nodes)")
    print(evaluation.format())
    in_order = [dict(s, recording=name) for name, spans in by_recording.items() for s in spans]
    print("\n".join(recognition_summary(in_order, truths, rate, parents)), flush=True)
    _offer_names(suggested_names(by_recording, truths), set(parents.values()), args, by_recording)
    return 0


# A suggestion is applied (--apply-names) when at least this share of the primitive's labelled frames have its
# label: a majority, so that one label is the primitive's.
NAME_SHARE = 0.5


def _learned_by(kb, by_recording) -> None:
    """Refuses a knowledge base that did not learn the reports' segments (the same source, frames and node at
    placement): names from another one's labels would name its unrelated primitives."""
    learned = {(r["source"], r["start"], r["end"], r["node"]) for r in kb.segment_rows()}
    for spans in by_recording.values():
        for s in spans:
            if (str(s["source"]), s["start"], s["end"], s.get("node")) not in learned:
                raise KnowledgeBaseError(
                    f"{shown(kb.path)} did not learn the reports' segments ({shown(s['source'])} frames "
                    f"{s['start']}-{s['end']} in node {s.get('node')} is not one of its segments): --apply-names "
                    f"names the primitives of the knowledge base the reports were learned into")


def _offer_names(suggestions, groups, args, by_recording) -> None:
    """Prints each primitive's majority label and its share (of inner groups too, which hold segments of their
    own); with --apply-names stores those held by a majority in the knowledge base (--kb), leaving the names
    given by hand (primctl kb name) as they are."""
    print("names the labels suggest (the label most of each primitive's frames have, its share of them):")
    for node, m in suggestions.items():
        print(f"  {node}: {m.label}  {100 * m.share:.0f} % of {m.frames} frames" + (" (a group)" if node in groups
                                                                                    else "")
              + ("" if m.share >= NAME_SHARE else "  (no majority: not applied)"))
    if not args.apply_names:
        print("(primctl eval ... --apply-names --kb KB names them; primctl kb name KB N NAME names one by hand)",
              flush=True)
        return
    reader = open_knowledge_base(args.kb)  # checked before the writer opens it: a refusal leaves it as it was
    try:
        _learned_by(reader, by_recording)
    finally:
        reader.close()
    kb = open_knowledge_base(args.kb, create=True)
    try:
        given = kb.name_rows()
        held = {node: m for node, m in suggestions.items() if m.share >= NAME_SHARE}
        kept = [f"{node} \"{given[node]['name']}\"" for node in held
                if node in given and given[node]["origin"] == "kb name"]
        applied = {node: m for node, m in held.items() if not (node in given and given[node]["origin"] == "kb name")}
        kb.set_names({node: (m.label, f"eval: {m.label} {100 * m.share:.0f} % of {m.frames} frames")
                      for node, m in applied.items()})
        applied = [f"{node} \"{m.label}\"" for node, m in applied.items()]
    finally:
        kb.close()
    progress(f"named in {args.kb}: {', '.join(applied) or 'none'}"
             + (f"; kept as named by hand: {', '.join(kept)}" if kept else ""))


def cmd_demo(args) -> int:
    """Learns the bundled CMU recordings and evaluates what was learned: the README's main job."""
    kb_path = os.path.join(args.output, "kb.sqlite")
    refuse_overwriting_inputs([("--config", args.config)],
                              [("knowledge base", kb_path), ("report", os.path.join(args.output, "report.json"))])
    config = load_config(args.config)
    paths = [str(data.recording(name)) for name in data.DEMO_RECORDINGS]
    os.makedirs(args.output, exist_ok=True)
    progress(f"primctl {__version__}: learning {len(paths)} bundled CMU recordings into {kb_path}")
    # Without --keep the old knowledge base is emptied once its lock is held (not under another writer's feet).
    try:
        with terminating_as_interrupted():
            run, segments, kb = learn_files(paths, config, kb_path=kb_path, command="primctl demo",
                                            fresh=not args.keep)
    except KeyboardInterrupt:
        ignore_further_interrupts()
        raise Interrupted(f"interrupted: {_saved_note(kb_path)}") from None
    kb.close()
    report = learning_report(run, segments)
    report_path = os.path.join(args.output, "report.json")
    write_report(report, report_path)
    truths = load_truths(data.label_files())
    by_recording = {}
    for s in report["segments"]:
        by_recording.setdefault(recording_name(s["source"]), []).append(s)
    evaluation = evaluate_learning(by_recording, truths, 120.0, node_count=len(report["nodes"]))
    primitives = sum(1 for n in report["nodes"] if n["primitive"])
    print(f"learned {len(segments)} segments into {len(report['nodes']) - 1} groups ({primitives} primitives) and "
          f"{len(report['edges'])} transitions; report {report_path}, knowledge base {kb_path}")
    print(evaluation.format())
    in_order = [dict(s, recording=recording_name(s["source"])) for s in report["segments"]]
    print("\n".join(recognition_summary(in_order, truths, 120.0, _node_parents(report["nodes"]))), flush=True)
    # What to look at next, as commands that run as printed: the pictures beside the knowledge base, of a node
    # that is a primitive (node 1 may be a group of them).
    first = min((n["id"] for n in report["nodes"] if n["primitive"]), default=None)
    kb, tree = shlex.quote(kb_path), shlex.quote(os.path.join(args.output, "tree.svg"))
    primitive = "" if first is None else (f"; primctl show primitive {first} --kb {kb} -o "
                                          f"{shlex.quote(os.path.join(args.output, f'p{first}.gif'))}")
    print(f"next: primctl kb info {kb}; primctl show tree --kb {kb} -o {tree}{primitive}")
    return 0
