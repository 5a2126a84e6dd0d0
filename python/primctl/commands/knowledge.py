"""The commands over a knowledge base: `kb info|report`, `generate` (a primitive's motion) and `sequence`
(paths and random walks over the primitive graph)."""

from __future__ import annotations

from primctl.commands.common import progress, refuse_overwriting_inputs
from primctl.commands.errors import CommandError
from primctl.kb.generation import format_sequence, generate_primitive, primitive_sequence, write_motion_csv
from primctl.kb.reports import report_text, write_report
from primctl.kb.view import describe, report_of


def cmd_kb(args) -> int:
    if args.action == "info":
        print(describe(args.kb))
        return 0
    if args.output is None:  # on stdout, for `| jq` and the like
        print(report_text(report_of(args.kb)), end="")
        return 0
    refuse_overwriting_inputs([("knowledge base", args.kb)], [("-o", args.output)])
    report = report_of(args.kb)
    write_report(report, args.output)
    progress(f"wrote {args.output}: {len(report['segments'])} segments of every session, {len(report['nodes'])} nodes")
    return 0


def cmd_generate(args) -> int:
    refuse_overwriting_inputs([("--kb", args.kb)], [("-o", args.output)])
    motion = generate_primitive(args.kb, args.primitive, smoothing=args.smoothing)
    write_motion_csv(motion, args.output)
    progress(f"wrote {args.output}: primitive {args.primitive}, {len(motion.frames)} frames "
             f"({len(motion.frames) / motion.rate:.2f} s at {motion.rate:g} Hz), {len(motion.channels)} joints channels")
    return 0


def cmd_sequence(args) -> int:
    if args.to is None and args.sample is None:
        raise CommandError("sequence needs --to B (most likely path) or --sample K (random walk of K steps)")
    path = primitive_sequence(args.kb, args.from_, to=args.to, sample=args.sample, seed=args.seed)
    print(format_sequence(args.kb, path))
    return 0 if path else 1
