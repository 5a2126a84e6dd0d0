"""The primctl command line."""

from __future__ import annotations

import argparse
import os
import sys
import time

from primctl import __version__


class CommandError(Exception):
    """A user-facing failure: printed as 'primctl: <message>' with exit status 2."""


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _segment_files(paths, config, asf=None):
    from primctl.mocap import read_amc
    from primctl.segmentation import segment_motion

    results = []
    for index, path in enumerate(paths, start=1):
        started = time.perf_counter()
        motion = read_amc(path, skeleton=asf)
        result = segment_motion(motion, config)
        elapsed = time.perf_counter() - started
        _progress(f"[{index}/{len(paths)}] {motion.name}: {len(motion)} frames -> {len(result.segments())} segments "
                  f"in {elapsed:.2f} s ({len(motion) / max(elapsed, 1e-9):,.0f} frames/s, "
                  f"sigma {result.kernel_width:.3f})")
        results.append(result)
    return results


def cmd_segment(args) -> int:
    from primctl.config import load_config
    from primctl.reports import segmentation_report, write_report

    config = load_config(args.config)
    results = _segment_files(args.files, config, asf=args.asf)
    report = segmentation_report(results, [os.fspath(p) for p in args.files])
    write_report(report, args.report)
    _progress(f"wrote {args.report} ({len(report['segments'])} segments)")
    return 0


def _print_segment_table(predicted, truths, config, baselines, penalty, frame_rate):
    from primctl.evaluation import evaluate_segmentations

    table = evaluate_segmentations(predicted, truths, config, frame_rate, baselines=baselines,
                                   kernel_cpd_penalty=penalty)
    print(f"boundary recall / precision (ground-truth windows widened by 0.5 s; {frame_rate:g} fps)")
    print(table.format())
    return table


def cmd_eval(args) -> int:
    from primctl.config import load_config
    from primctl.evaluation import load_truths, resolve_source
    from primctl.labels import recording_name
    from primctl.reports import boundaries_of, read_report

    if args.what != "segments":
        raise CommandError(f"unknown evaluation '{args.what}' (known: segments)")
    truths = load_truths(args.labels)
    predicted = {}
    for report_path in args.reports:
        for source, spans in read_report(report_path).items():
            name = recording_name(source)
            if name not in truths:
                _progress(f"note: no labels for {source} (labels know {', '.join(sorted(truths))}); skipped")
                continue
            predicted[name] = (resolve_source(source, report_path), boundaries_of(spans))
    if not predicted:
        raise CommandError("no recording of the reports has labels")
    _print_segment_table(predicted, truths, load_config(args.config), not args.no_baselines, args.kernel_cpd_penalty,
                         args.frame_rate)
    return 0


def cmd_demo(args) -> int:
    """Segments the bundled CMU recordings and evaluates them: the README's main job."""
    from primctl import data
    from primctl.config import load_config
    from primctl.evaluation import load_truths
    from primctl.reports import segmentation_report, write_report

    config = load_config(args.config)
    paths = [str(data.recording(name)) for name in data.DEMO_RECORDINGS]
    _progress(f"primctl {__version__}: segmenting {len(paths)} bundled CMU recordings")
    results = _segment_files(paths, config)
    os.makedirs(args.output, exist_ok=True)
    report_path = os.path.join(args.output, "segments.json")
    write_report(segmentation_report(results, paths), report_path)
    _progress(f"wrote {report_path}")
    truths = load_truths(data.label_files())
    predicted = {name: (path, list(result.boundaries)) for name, path, result in
                 zip(data.DEMO_RECORDINGS, paths, results)}
    from primctl.baselines import KERNEL_CPD_PENALTY
    _print_segment_table(predicted, truths, config, True, KERNEL_CPD_PENALTY, 120.0)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="primctl", description="Online acquisition of motion primitives.")
    parser.add_argument("--version", action="version", version=f"primctl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    segment = sub.add_parser("segment", help="segment recordings with the streaming segmenter")
    segment.add_argument("files", nargs="+", help="AMC files (.amc or .amc.gz)")
    segment.add_argument("--config", help="TOML configuration ([input], [segmentation])")
    segment.add_argument("--asf", help="ASF skeleton (default: one found beside each AMC, if any)")
    segment.add_argument("--report", required=True, help="JSON report to write")
    segment.set_defaults(handler=cmd_segment)

    evaluate = sub.add_parser("eval", help="evaluate reports against human labels")
    evaluate.add_argument("what", choices=["segments"], help="what to evaluate")
    evaluate.add_argument("reports", nargs="+", help="JSON reports written by primctl segment")
    evaluate.add_argument("--labels", nargs="+", required=True, help="label files (*.segments.txt, *.labels12.txt)")
    evaluate.add_argument("--config", help="configuration the baselines preprocess with (default: defaults)")
    evaluate.add_argument("--frame-rate", type=float, default=120.0, help="frame rate of the recordings (CMU: 120)")
    evaluate.add_argument("--no-baselines", action="store_true", help="skip the fixed-length and KernelCPD baselines")
    evaluate.add_argument("--kernel-cpd-penalty", type=float, default=None, help="KernelCPD penalty (default: 10)")
    evaluate.set_defaults(handler=cmd_eval)

    demo = sub.add_parser("demo", help="segment and evaluate the bundled CMU recordings")
    demo.add_argument("--config", help="TOML configuration")
    demo.add_argument("--output", default="out/demo", help="folder for the report (default: out/demo)")
    demo.set_defaults(handler=cmd_demo)
    return parser


def main(argv=None) -> int:
    from primctl.config import ConfigError
    from primctl.mocap import MocapFormatError
    from primctl.reports import ReportError

    args = build_parser().parse_args(argv)
    if getattr(args, "kernel_cpd_penalty", 0) is None:
        from primctl.baselines import KERNEL_CPD_PENALTY
        args.kernel_cpd_penalty = KERNEL_CPD_PENALTY
    try:
        return args.handler(args)
    except (CommandError, ConfigError, MocapFormatError, ReportError) as error:
        print(f"primctl: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
