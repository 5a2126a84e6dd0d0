"""The primctl command line: the parser, the table of commands and the exit status of every kind of failure.
The commands' bodies are in primctl/commands/, imported only when their command runs."""

from __future__ import annotations

import argparse
import datetime
import errno
import importlib
import math
import os
import platform
import re
import shlex
import sys
import tempfile
import traceback
import warnings

from primctl import __version__, _core
from primctl.commands.errors import CommandError, InputError, Interrupted, LiveError, ignore_further_interrupts, \
    restore_interrupts
from primctl.config import STREAM_RATES, ConfigError
from primctl.entry import interrupts_held
from primctl.kb.generation import SMOOTHING_RANGE
from primctl.kb.store import KnowledgeBaseError
from primctl.kinematics.robots import KNOWN_ROBOTS
from primctl.kinematics.lab_frame import UP_AXIS_CHOICES
from primctl.kinematics.markerset import DEFAULT_MARKER_SET, MARKER_SETS
from primctl.printable import shown

# Exit statuses (the --help epilog and the README list them): one per kind of failure.
EXIT_OK = 0
EXIT_NOTHING = 1           # the command ran but found nothing (sequence: no path; start: the engine failed)
EXIT_USAGE = 2             # bad arguments or options (argparse's own errors too)
EXIT_INPUT = 3             # an input file is malformed: recording, skeleton, labels, report, marker set, log
EXIT_SETTINGS = 4          # a settings (TOML) file or value is wrong
EXIT_KNOWLEDGE_BASE = 5    # the knowledge base cannot be used or written
EXIT_ENGINE = 6            # the C++ core refused its input, or the live engine failed
EXIT_FILE = 7              # the operating system refused a file: missing, unreadable, read-only, disk full
EXIT_INTERNAL = 70         # a bug: the traceback is in the log file the message names
EXIT_INTERRUPTED = 130     # Ctrl-C
EXIT_BROKEN_PIPE = 141     # the output's reader left (as a shell reports SIGPIPE: `primctl kb info KB | head`)

EXIT_CODES_TEXT = """exit status:
  0 done   1 nothing found (sequence) or the engine ended badly (start)   2 bad arguments
  3 malformed or missing input file (a missing settings file: 4)   4 bad settings   5 knowledge base
  (start: saving failed)   6 engine (core or live; start: the engine or the bus failed)   7 file system
  (an output or folder unreadable, read-only, disk full)   70 internal error (traceback in
  $XDG_STATE_HOME/primctl/, default ~/.local/state/primctl/)   130 interrupted (Ctrl-C; start ends its
  session cleanly on Ctrl-C and exits 0)   141 the output's reader left (`| head`)"""


LCM_URL_HELP = "LCM URL (default: LCM's own, UDP multicast on the lab network)"
# The transports LCM (1.5) knows, as URL schemes.
LCM_SCHEMES = ("udpm", "mpudpm", "tcpq", "memq", "file")


def lcm_url(text: str) -> str:
    """argparse type of --url: empty (LCM's default) or '<scheme>://...' with a scheme LCM knows and, where the
    URL has one, a port in 1..65535. Refused before anything starts."""
    if text == "":
        return text
    scheme, sep, rest = text.partition("://")
    if not sep or not scheme:
        raise argparse.ArgumentTypeError(f"{shown(text)!s} is not an LCM URL (like udpm://239.255.76.67:7667?ttl=0, "
                                         f"tcpq://host:port, memq://, file:///path.log?mode=r)")
    if scheme not in LCM_SCHEMES:
        raise argparse.ArgumentTypeError(f"LCM knows no transport '{shown(scheme)}' (known: {', '.join(LCM_SCHEMES)})")
    address = rest.split("?", 1)[0]
    if scheme in ("udpm", "mpudpm", "tcpq") and ":" in address:
        port = address.rsplit(":", 1)[1]
        if not (port.isascii() and port.isdigit() and 1 <= int(port) <= 65535):
            raise argparse.ArgumentTypeError(f"{shown(text)}: the port must be a number in 1..65535, got "
                                             f"'{shown(port)}'")
    if scheme == "file" and not address:
        raise argparse.ArgumentTypeError(f"{shown(text)}: a file:// URL needs the log's path")
    return text


def _integer_in(low: int, high: int, what: str = "a whole number", name: str = "", note: str = ""):
    """argparse type: a whole number in [low, high] ("'x' is not <what>", "<name>N is out of range [..]<note>")."""
    def parse(text: str) -> int:
        # ASCII digits only: int() also reads "1_0" as 10 and other scripts' digits, which nobody means as them.
        if re.fullmatch(r"[+-]?[0-9]+", text.strip()) is None:
            raise argparse.ArgumentTypeError(f"'{shown(text)}' is not {what}")
        value = int(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{name}{value} is out of range [{low}, {high}]{note}")
        return value
    return parse


def replay_speed(text: str) -> float:
    """argparse type of --speed: 0 (as fast as the bus takes them) or a factor of real time in [0.001, 1000]."""
    value = _number_in(0.0, 1000.0)(text)
    if 0 < value < 0.001:
        raise argparse.ArgumentTypeError(f"{shown(text)} is too slow: 0 (as fast as possible) or [0.001, 1000]")
    return value


def duration_seconds(text: str) -> float:
    """argparse type of record's --duration: a finite number of seconds above 0 (at most a year)."""
    value = _number_in(0.0, 366 * 86400.0)(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{shown(text)}: a duration is more than 0 seconds")
    return value


def mcap_output(text: str) -> str:
    """argparse type of record's -o: a .mcap file (replacing a recording of another kind by an MCAP under its
    name would lose it)."""
    if not text.lower().endswith(".mcap"):
        raise argparse.ArgumentTypeError(f"{shown(text)}: primctl record writes MCAP files, named .mcap")
    return text


# ruptures' KernelCPD takes a penalty above 0 only (an assertion otherwise); infinity gives a table of nan.
KERNEL_CPD_PENALTY_RANGE = (1e-9, 1e9)


# --frame-rate of the commands that read AMC files (commands/inputs.py, amc_frame_rate).
AMC_RATE_HELP = ("the frame rate of the AMC files, 1 to 10000 Hz (they do not say it; default 120, CMU's; some CMU "
                 "trials are 60); other recordings say their own")


def frame_rate(text: str) -> float:
    """argparse type of a stream's frame rate in Hz, the range of input.processing_rate."""
    return _number_in(STREAM_RATES.low, STREAM_RATES.high)(text)


# LCM refuses channel names over 63 bytes ("channel name too long"); the longest name a prefix is put before is
# TRANSITION (10 characters).
MAX_PREFIX = 63 - len("TRANSITION")


def channel_prefix(text: str) -> str:
    """argparse type of --prefix: letters, digits and _ . - / only, at most MAX_PREFIX characters."""
    if not text or len(text) > MAX_PREFIX or not all(c.isascii() and (c.isalnum() or c in "_.-/") for c in text):
        raise argparse.ArgumentTypeError(f"'{shown(text)}' is not a channel prefix: 1 to {MAX_PREFIX} letters, "
                                         f"digits or _ . - /")
    return text


# argparse type of --view-port: 0 (any free port) to 65535.
port_number = _integer_in(0, 65535, what="a port number", name="port ", note=" (0: any free port)")
# argparse type of a primitive's number (the tree's nodes are numbered from 1, as the core's ints).
primitive_number = _integer_in(1, 2 ** 31 - 1, what="a primitive number", name="primitive ")
# argparse type of --seed: the core's random generators take a 64-bit unsigned seed (numpy's any of them).
random_seed = _integer_in(0, 2 ** 64 - 1, what="a seed (a whole number)", name="seed ")
# The longest random walk `sequence --sample` takes: each step is a primitive printed and, with --export,
# generated; a walk this long already runs for minutes.
MAX_SAMPLE_STEPS = 10000
walk_steps = _integer_in(0, MAX_SAMPLE_STEPS, what="a number of transitions", name="--sample ")


def _number_in(low: float, high: float):
    """argparse type: a finite number in [low, high]."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{shown(text)}' is not a number") from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f"{shown(text)} is out of range [{low:g}, {high:g}]")
        return value
    return parse


# Every command by the module of its body in primctl/commands/: a command is its words on the command line ("kb
# info", "eval segments"); its body is cmd_<words joined by _> there ("cmd_kb_info").
COMMAND_MODULES = {
    "offline": ("segment", "learn", "eval primitives", "eval segments", "demo"),
    "knowledge": ("kb info", "kb report", "kb name", "generate", "sequence"),
    "live": ("start",),
    "bus": ("replay", "record", "spy"),
    "models": ("model from-asf", "model from-bvh", "show tree", "show graph", "show primitive", "show pose",
               "show segments"),
    "markers": ("ik", "calibrate"),
    "robot": ("retarget",),
}
# Each command's body as (module, function): the module is imported when its command runs, so that
# `primctl --help` and each command import only what they use.
COMMANDS = {command: (f"primctl.commands.{module}", "cmd_" + re.sub(r"[ -]", "_", command))
            for module, commands in COMMAND_MODULES.items() for command in commands}
# `primctl eval REPORT...` is `primctl eval primitives REPORT...` (the subcommand eval runs when none is named).
DEFAULT_SUBCOMMANDS = {"eval": "primitives"}


def _handler(command: str):
    """The function that runs `command` (its module imported now, a Ctrl-C meanwhile held until it is)."""
    module, function = COMMANDS[command]
    with interrupts_held():
        return getattr(importlib.import_module(module), function)


def _command(sub, words: str, **kwargs) -> argparse.ArgumentParser:
    """The parser of a command (its last word, under `sub`); parse_args() tells which ran as args.command."""
    parser = sub.add_parser(words.rsplit(" ", 1)[-1], **kwargs)
    parser.set_defaults(command=words)
    return parser


def _with_default_subcommand(argv: list[str]) -> list[str]:
    """argv with the default subcommand put in where a command that has one is given without any."""
    if argv and argv[0] in DEFAULT_SUBCOMMANDS:
        words = {c.split(" ", 1)[1] for c in COMMANDS if c.startswith(argv[0] + " ")}
        if len(argv) > 1 and argv[1] not in words and argv[1] not in ("-h", "--help"):
            return [argv[0], DEFAULT_SUBCOMMANDS[argv[0]]] + argv[1:]
    return argv


def robot_spec(text: str) -> str:
    """argparse type of --robot: a known robot, FILE.urdf (its map FILE.toml beside it) or a MAP.toml."""
    from primctl.kinematics.robots import unknown_robot

    unknown = unknown_robot(text)
    if unknown:
        raise argparse.ArgumentTypeError(unknown)
    return text


ROBOT_HELP = (f"retarget to this robot first ({', '.join(KNOWN_ROBOTS)}, FILE.urdf with FILE.toml beside it, or a "
              f"MAP.toml; docs/retargeting.md)")


def _add_body_options(parser, subject: bool = True) -> None:
    """The options of C3D marker input (learn, start, replay, show pose, ik, calibrate): the body model, its
    marker set (or a calibrated subject, which has both), the file's labels and the lab's up axis."""
    parser.add_argument("--model", help="URDF body model for markers (default: shipped CMU subject 86)")
    parser.add_argument("--marker-set", help="marker set of the model: cmu41, plug-in-gait, plug-in-gait-lower "
                                             "(each Plug-in Gait set also -sacr: SACR for LPSI, RPSI), body25 "
                                             "(markerless keypoints), standard34 (shipped, for the shipped model) "
                                             "or a TOML file; default: the shipped set the file's labels match "
                                             "best")
    parser.add_argument("--label-map", help="TOML [labels] table mapping a C3D or TRC file's labels to marker names")
    parser.add_argument("--up-axis", choices=UP_AXIS_CHOICES, default="auto",
                        help="the lab's up axis in C3D and TRC files and in a marker stream listened to (default "
                             "auto: as a C3D file says in POINT:Y_SCREEN, else as its markers show; a stream is taken "
                             "as Y up and its first frames checked)")
    if subject:
        parser.add_argument("--subject", help="a calibrated subject (primctl calibrate's folder) instead of --model "
                                              "and --marker-set")


def occlusion_share(text: str) -> float:
    """argparse type of --dropout: a share in [0, 1) (1 would hide every marker: nothing to solve)."""
    value = _number_in(0.0, 1.0)(text)
    if value >= 1.0:
        raise argparse.ArgumentTypeError(f"{shown(text)} is out of range [0, 1): a share of the markers, below 1")
    return value


def _add_marker_options(parser, virtual_help: str) -> None:
    """The options of marker input (learn, start, replay, retarget): the body model and virtual markers (their
    defaults None, so that one given without --virtual-markers is refused: commands/inputs.py)."""
    parser.add_argument("--virtual-markers", action="store_true", help=virtual_help)
    parser.add_argument("--noise-mm", type=_number_in(0.0, 1000.0),
                        help="virtual markers: standard deviation of the Gaussian noise, 0 to 1000 mm (default 0)")
    parser.add_argument("--dropout", type=occlusion_share,
                        help="virtual markers: the share of marker samples occluded, in [0, 1), in occlusions of "
                             "10 frames (default 0)")
    parser.add_argument("--seed", type=random_seed, help="virtual markers: random seed, 0 to 2^64-1 (default 0)")
    _add_body_options(parser)


def frame_range(text: str) -> tuple[int, int | None]:
    """argparse type of --frames: A:B (frames A to B-1, 0-based; either may be left out)."""
    first, sep, last = text.partition(":")
    try:
        start = int(first) if first.strip() else 0
        end = int(last) if last.strip() else None
    except ValueError:
        start, end = -1, None
    if not sep or start < 0 or (end is not None and end <= start):
        raise argparse.ArgumentTypeError(f"'{shown(text)}' is not a frame range A:B (0 <= A < B, e.g. 0:1200)")
    return start, end


# -- Named primitives and a recording's segments drawn (issue 15): one block, called by build_parser() with the
#    subcommand tables of `kb` and `show` and the parser of the primitives' evaluation; each command's body is
#    found by its words (COMMANDS below).
def add_naming_commands(kb_actions, pictures, evaluation) -> None:
    """`kb name KB N NAME` (or --clear), `show segments REPORT [--labels FILE...] -o timeline.png|svg`, and the
    evaluation of learned primitives' `--apply-names --kb KB` (store the names the labels suggest)."""
    evaluation.add_argument("--apply-names", action="store_true",
                            help="name each primitive after the label most of its frames have (a majority), in "
                                 "--kb; names given by hand (primctl kb name) are kept")
    evaluation.add_argument("--kb", help="--apply-names: the knowledge base the reports were learned into")
    name = _command(kb_actions, "kb name", help="give a primitive a name (shown in the pictures, notices, live view "
                                              "and exports), or --clear it",
                                 description="primctl kb name KB N walk: primitive N is called \"walk\" from now "
                                             "on; primctl kb name KB N --clear removes its name. Names stay "
                                             "whatever is learned into the knowledge base later.")
    name.add_argument("kb", help="knowledge base file")
    name.add_argument("primitive", type=primitive_number,
                      help="the primitive's number (primctl kb info lists them)")
    name.add_argument("name", nargs="?", help="its name: a word or a few (not a number alone), at most 64 "
                                              "characters")
    name.add_argument("--clear", action="store_true", help="remove the primitive's name")
    segments = _command(pictures, "show segments", help="a timeline of a recording's segments coloured by primitive, "
                                                    "against the human labels (.png or .svg)",
                                   description="primctl show segments REPORT [--labels FILE...] -o timeline.png: "
                                               "the segments of each recording of a learn report (primctl learn "
                                               "--report, primctl kb report) coloured by the primitive each "
                                               "belongs to, above the labels' segments when label files are "
                                               "given; lines mark primctl's boundaries.")
    segments.add_argument("report", help="JSON report of primctl learn (or primctl kb report)")
    segments.add_argument("--labels", nargs="+", help="label files (*.segments.txt, *.labels12.txt); default: "
                                                      "none, primctl's segments alone")
    segments.add_argument("--frame-rate", type=_number_in(1.0, 10000.0),
                          help="frame rate of the recordings, for the time axis (default: the one the report says, "
                               "as learn writes it; else 120, CMU's)")
    segments.add_argument("--labels-rate", type=_number_in(1.0, 10000.0),
                          help="the frame rate the label files count frames at (default: the recordings'; CMU's "
                               "labels count 120 Hz frames, for a 30 Hz copy give 120)")
    segments.add_argument("-o", "--output", required=True, help="picture to write (.png or .svg)")


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Every option's default in its help, "(default: X)", as ArgumentDefaultsHelpFormatter does, except where the
    help says it already (in words: "default 2", "LCM's own") or there is none to say (None, a flag's False)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (not action.option_strings or "default" in text or default is None or default is False
                or default == argparse.SUPPRESS or text == argparse.SUPPRESS):
            return action.help
        return f"{text} (default: %(default)s)".lstrip()


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line, like every other failure (exit status 2), and the defaults in the
    help of every command."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(EXIT_USAGE, f"{shown(self.prog)}: {shown(message)} (see {shown(self.prog)} --help)\n")


def _add_learning_commands(sub) -> argparse.ArgumentParser:
    """segment, learn and eval; returns the parser of eval primitives (the naming commands add to it)."""
    segment = _command(sub, "segment", help="segment recordings with the streaming segmenter")
    segment.add_argument("files", nargs="+", help="joint-angle recordings: AMC (.amc, .amc.gz) or BVH")
    segment.add_argument("--config", help="TOML configuration ([input], [segmentation])")
    segment.add_argument("--asf", help="ASF skeleton (default: one found beside each AMC, if any)")
    segment.add_argument("--report", required=True, help="JSON report to write")
    segment.add_argument("--frame-rate", type=frame_rate, help=AMC_RATE_HELP)

    learn = _command(sub, "learn", help="segment recordings and learn primitives, their tree and graph")
    learn.add_argument("files", nargs="+", help="recordings, learned in this order: AMC (.amc, .amc.gz) or BVH joint "
                                                "angles, C3D or TRC markers (through IK)")
    learn.add_argument("--kb", help="knowledge base (SQLite) to resume from and save to")
    learn.add_argument("--config", help="TOML configuration ([input], [segmentation], [tree], [recognition], "
                                        "[learner]; [ik] for markers, [retarget] with --robot)")
    learn.add_argument("--asf", help="ASF skeleton (default: one found beside each AMC, if any)")
    learn.add_argument("--report", help="JSON report to write")
    learn.add_argument("--frame-rate", type=frame_rate, help=AMC_RATE_HELP)
    _add_marker_options(learn, "turn joint-angle files into markers of the body model first and learn through IK")
    learn.add_argument("--robot", type=robot_spec, help=ROBOT_HELP + ": learn in the robot's joint space")

    evaluate = sub.add_parser("eval", help="evaluate reports against human labels",
                              description="primctl eval [primitives] REPORT... --labels FILE...: boundaries and "
                                          "learned labelling (primitives, the default); primctl eval segments "
                                          "REPORT... --labels FILE...: boundaries only, against KernelCPD")
    evaluations = evaluate.add_subparsers(dest="subcommand", required=True)
    for words, what, help_text in (
            ("eval primitives", "JSON reports of primctl learn", "the learned primitives and the boundaries "
                                                                 "(primctl eval REPORT... runs this)"),
            ("eval segments", "JSON reports of primctl segment or learn", "the boundaries only, with the "
                                                                          "fixed-length and KernelCPD baselines")):
        evaluation = _command(evaluations, words, help=help_text)
        if words == "eval primitives":
            eval_primitives = evaluation
        evaluation.add_argument("reports", nargs="+", help=what)
        evaluation.add_argument("--labels", nargs="+", required=True,
                                help="label files (*.segments.txt, *.labels12.txt)")
        evaluation.add_argument("--config", help="configuration the baselines preprocess with (default: defaults)")
        evaluation.add_argument("--frame-rate", type=frame_rate,
                                help="frame rate of the recordings, 1 to 10000 Hz (default: the one the reports say, "
                                     "as learn and segment write it; else 120, CMU's)")
        evaluation.add_argument("--labels-rate", type=frame_rate,
                                help="the frame rate the label files count frames at, 1 to 10000 Hz, each "
                                     "recording's labels turned into its own frames (default: they count the "
                                     "recording's; CMU's labels count 120 Hz frames, for a 30 Hz copy give 120)")
        evaluation.add_argument("--no-baselines", action="store_true",
                                help="skip the fixed-length and KernelCPD baselines")
        if words == "eval segments":
            evaluation.add_argument("--kernel-cpd-penalty", type=_number_in(*KERNEL_CPD_PENALTY_RANGE),
                                    default=None, help="KernelCPD penalty, more than 0 (ruptures asks it), at most "
                                                       "1e9 (default: 10)")
    return eval_primitives


def _add_knowledge_commands(sub):
    """kb, generate and sequence: what a knowledge base holds; returns kb's subcommands."""
    kb = sub.add_parser("kb", help="inspect a knowledge base, name its primitives")
    kb_actions = kb.add_subparsers(dest="subcommand", required=True)
    kb_info = _command(kb_actions, "kb info", help="the tree, graph and sessions as text")
    kb_info.add_argument("kb", help="knowledge base file")
    kb_report = _command(kb_actions, "kb report", help="the learn report of every session (JSON)")
    kb_report.add_argument("kb", help="knowledge base file")
    kb_report.add_argument("-o", "--output", help="the JSON file to write (default: standard output)")

    generate = _command(sub, "generate", help="generate the motion of a learned primitive")
    generate.add_argument("--kb", required=True, help="knowledge base (SQLite) to read")
    generate.add_argument("--primitive", type=primitive_number, required=True,
                          help="the primitive's number (a leaf of the tree: primctl kb info marks them *)")
    generate.add_argument("-o", "--output", required=True,
                          help="CSV file: time, then one column per joint channel; or .bvh, the motion on the "
                               "skeleton learned from (a robot knowledge base: per URDF joint, radians; or .json "
                               "with the URDF's name and joint order)")
    generate.add_argument("--smoothing", type=_number_in(*SMOOTHING_RANGE), default=None,
                          help="low-pass width in frames, 0 to 1000 (default: none, the exemplars' motion as it "
                               "is; a primitive that kept no exemplar: 2)")

    sequence = _command(sub, "sequence", help="sequences of primitives from the learned graph")
    sequence.add_argument("--kb", required=True, help="knowledge base (SQLite) to read")
    sequence.add_argument("--from", dest="from_", type=primitive_number, required=True, metavar="N",
                          help="start primitive (or group: kb info lists both)")
    walk = sequence.add_mutually_exclusive_group()
    walk.add_argument("--to", type=primitive_number, help="target primitive: print the most likely path")
    walk.add_argument("--sample", type=walk_steps, help=f"print a random walk of this many transitions (0 to "
                                                        f"{MAX_SAMPLE_STEPS})")
    sequence.add_argument("--seed", type=random_seed, default=0, help="--sample: random seed (0 to 2^64-1)")
    sequence.add_argument("--export", help="also write the sequence's generated motion (CSV, or BVH on the "
                                           "skeleton learned from; a robot knowledge base's: URDF joints in "
                                           "radians, .csv or .json)")
    return kb_actions


def _add_retarget_command(sub) -> None:
    """retarget: a recording on a robot."""
    retarget = _command(sub, "retarget", help="retarget a recording to a robot: its joint trajectory (CSV, JSON)",
                              description="The human body of a recording (AMC angles on the CMU body model, or "
                                          "markers through IK) retargeted to a robot frame by frame; prints the "
                                          "checks of the result.")
    retarget.add_argument("source", help="recording: AMC (.amc, .amc.gz), BVH, C3D or TRC markers, or AMC with "
                                          "--virtual-markers")
    retarget.add_argument("--robot", type=robot_spec, required=True, help=ROBOT_HELP)
    retarget.add_argument("-o", "--output", required=True,
                          help="motion.csv (time, then URDF joints in radians) or motion.json (with the URDF's name, "
                               "joint order and the base's pose)")
    retarget.add_argument("--config", help="TOML configuration ([retarget]; [ik] for markers)")
    retarget.add_argument("--asf", help="ASF skeleton (default: one found beside the AMC, if any)")
    retarget.add_argument("--frame-rate", type=frame_rate, help=AMC_RATE_HELP + " (the trajectory's time and the "
                                                                               "robot's velocity limits per frame)")
    _add_marker_options(retarget, "turn the joint-angle file into markers first and retarget the IK's result")


def _add_start_command(sub) -> None:
    """start: the live engine and its session."""
    start = _command(sub, "start", help="run the live engine on LCM: replay a file into it, or listen to the lab")
    start.add_argument("--source", help="'lcm' (listen to marker frames on the bus), or a file to replay (AMC, "
                                        "BVH, C3D, TRC, an MCAP file primctl record made or an LCM log); "
                                        "default: the bundled CMU recording 86_01")
    start.add_argument("--url", default="", type=lcm_url, help=LCM_URL_HELP)
    start.add_argument("--prefix", default="PRIMCTL_", type=channel_prefix,
                       help="channel name prefix: sessions with different prefixes share a bus without seeing "
                            "each other's messages (default PRIMCTL_)")
    start.add_argument("--config", help="TOML configuration")
    start.add_argument("--kb", help="knowledge base to continue from and to save every change in")
    start.add_argument("--speed", type=replay_speed,
                       help="replay speed (1: real time, 0: as fast as possible; up to 1000; default 1)")
    start.add_argument("--rate", type=frame_rate,
                       help="the frame rate (Hz; default 120) of the marker frames listened to (--source lcm), or of "
                            "an AMC file replayed or named by --joints-like (AMC files do not say it; CMU's are 120, "
                            "some 60)")
    start.add_argument("--realtime-priority", type=_integer_in(0, 99), default=0,
                       help="run the engine's receiving thread at this SCHED_FIFO priority (1-99; needs root or "
                            "CAP_SYS_NICE): no frame lost on a busy machine (docs/live.md); default 0, off")
    start.add_argument("--joints-like", help="--source lcm: listen to joint frames laid out (and timed) like this "
                                             "recording (AMC, BVH) instead of marker frames")
    _add_marker_options(start, "replay a joint-angle file as markers")
    start.add_argument("--robot", type=robot_spec, help=ROBOT_HELP + ": the engine retargets every frame to it and "
                                                              "learns in the robot's joint space (a robot knowledge "
                                                              "base); the live view draws the robot")
    start.add_argument("--quiet", action="store_true", help="only the closing summary")
    start.add_argument("--no-view", action="store_true", help="do not serve the live view")
    # (8766: the live view has 8765, Foxglove's usual port)
    start.add_argument("--foxglove", type=port_number, nargs="?", const=8766, metavar="PORT",
                       help="also serve the session to Foxglove on ws://127.0.0.1:PORT (default port: %(const)s; "
                            "not with --isolated, whose namespace would hold the server)")
    start.add_argument("--view-port", type=port_number,
                       help="port of the live view on 127.0.0.1 (default 8765; a free one if it is taken)")
    start.add_argument("--linger", action="store_true",
                       help="keep serving the live view after the session, until Ctrl-C (to look at what was "
                            "learned and play primitives back)")
    start.add_argument("--view-fd", type=int, help=argparse.SUPPRESS)  # a listening socket made by --isolated
    start.add_argument("--isolated", action="store_true",
                       help="run inside a private network namespace (needs root), so that LCM's multicast stays "
                            "on this machine; the live view is still served here")


def _add_bus_commands(sub) -> None:
    """replay, record and spy: the bus without the engine."""
    replay_cmd = _command(sub, "replay", help="publish a recording on LCM (AMC, BVH, C3D, TRC, MCAP, LCM log)")
    replay_cmd.add_argument("file")
    replay_cmd.add_argument("--url", default="", type=lcm_url, help=LCM_URL_HELP)
    replay_cmd.add_argument("--speed", type=replay_speed, default=1.0,
                            help="1: real time, 0: as fast as possible (up to 1000)")
    replay_cmd.add_argument("--prefix", type=channel_prefix,
                            help="channel name prefix (default PRIMCTL_; a recording of the bus goes out on the "
                                 "channels it was recorded on, its input frames under this prefix when given)")
    replay_cmd.add_argument("--config", help="TOML configuration ([input].angle_scale)")
    replay_cmd.add_argument("--frame-rate", type=frame_rate, help=AMC_RATE_HELP)
    _add_marker_options(replay_cmd, "publish a joint-angle file as markers")
    replay_cmd.add_argument("--robot", type=robot_spec,
                            help="for an engine learning on this robot (start --source lcm --robot R --joints-like "
                                 "FILE): a joint-angle file goes out as the human body's configurations (URDF joints "
                                 "and the base pose), which the engine retargets; markers go out as they are")

    record = _command(sub, "record", help="record every LCM channel to MCAP (raw LCM + Foxglove's schemas)")
    record.add_argument("-o", "--output", required=True, type=mcap_output,
                        help="MCAP file (.mcap); an existing one is not replaced without --force")
    record.add_argument("--force", action="store_true", help="replace the output if it exists")
    record.add_argument("--url", default="", type=lcm_url, help=LCM_URL_HELP)
    record.add_argument("--duration", type=duration_seconds, help="seconds, more than 0 (default: until Ctrl-C)")
    record.add_argument("--model", help="URDF the joint frames are posed on, or the BVH file whose skeleton they "
                                        "turn (default: the bundled CMU 86 body)")
    record.add_argument("--robot", type=robot_spec, help=ROBOT_HELP + ": a session on this robot (start --robot): "
                        "its configurations (ROBOT) posed on it for Foxglove, the human's recorded raw")
    record.add_argument("--up-axis", choices=UP_AXIS_CHOICES, default="auto",
                        help="the up axis of a lab's marker stream (as start --source lcm --up-axis was told): its "
                             "markers turned into the body's frame for Foxglove, as the engine fits them (default "
                             "auto: they come in it), the raw messages kept as sent")

    spy = _command(sub, "spy", help="lcm-spy with primctl's message types, so every channel decodes")
    spy.add_argument("--url", default="", type=lcm_url, help=LCM_URL_HELP)


def _add_model_commands(sub) -> None:
    """model from-asf, model from-bvh."""
    model = sub.add_parser("model", help="body models: convert an ASF or BVH skeleton to URDF")
    models = model.add_subparsers(dest="subcommand", required=True)
    from_asf = _command(models, "model from-asf", help="an ASF skeleton as a URDF body model (and its marker set)")
    from_asf.add_argument("skeleton", help="ASF file")
    from_asf.add_argument("-o", "--output", required=True, help="URDF file to write")
    from_asf.add_argument("--full", action="store_true", help="keep every DoF (62 with the base) instead of the "
                                                              "reduced default (54: fingers, thumbs, toes fixed)")
    from_asf.add_argument("--markers", help="also write a marker set (TOML) for the model here")
    from_asf.add_argument("--marker-set", choices=tuple(MARKER_SETS), help="the set --markers writes, placed on the "
                          f"skeleton (default {DEFAULT_MARKER_SET}; cmu41 and the plug-in-gait ones are the labs' "
                          "sets)")
    from_asf.add_argument("--name", help="robot name in the URDF (default: the file name)")
    from_bvh = _command(models, "model from-bvh", help="a BVH file's skeleton as a URDF body model (what its poses "
                        "are drawn and recorded on)")
    from_bvh.add_argument("recording", help="BVH file")
    from_bvh.add_argument("-o", "--output", required=True, help="URDF file to write")
    from_bvh.add_argument("--name", help="robot name in the URDF (default: the file name)")


def _add_show_commands(sub):
    """show tree, graph, primitive and pose; returns show's subcommands."""
    show_cmd = sub.add_parser("show", help="draw the tree, the graph, a primitive's motion or a recording's pose",
                              description="tree/graph: GraphViz drawing (.svg, .png, .pdf, or the DOT source "
                                          ".dot or .gv) of a knowledge base; "
                                          "primitive N: its generated motion on the body (.gif, or .png strip); "
                                          "pose FILE@FRAME: one frame of an AMC, C3D or TRC file (.png)")
    pictures = show_cmd.add_subparsers(dest="subcommand", required=True)
    for words, help_text in (("show tree", "the primitive tree (GraphViz: .svg, .png, .pdf, or DOT .dot or .gv)"),
                             ("show graph", "the graph of transitions between primitives (GraphViz: .svg, .png, .pdf, "
                                            "or DOT .dot or .gv)")):
        drawing = _command(pictures, words, help=help_text)
        drawing.add_argument("--kb", required=True, help="knowledge base")
        drawing.add_argument("-o", "--output", required=True, help="picture to write (.svg, .png, .pdf), or its DOT "
                             "source (.dot, .gv: for GraphViz's own tools)")
    primitive = _command(pictures, "show primitive", help="a primitive's generated motion on the body (.gif, or a "
                                                         ".png strip)")
    primitive.add_argument("primitive", type=primitive_number,
                           help="the primitive's number (a leaf of the tree: primctl kb info marks them *)")
    primitive.add_argument("--kb", required=True, help="knowledge base")
    primitive.add_argument("-o", "--output", required=True, help="picture to write (.gif, .png)")
    _add_body_options(primitive)
    pose = _command(pictures, "show pose", help="one frame of an AMC, C3D or TRC file on the body, of a BVH "
                                                  "file on its own skeleton (.png)")
    pose.add_argument("target", metavar="FILE@FRAME", help="the recording and the frame, e.g. 86_01.amc.gz@120")
    pose.add_argument("-o", "--output", required=True, help="picture to write (.png)")
    pose.add_argument("--robot", type=robot_spec, help="retarget the frame to this robot and draw its meshes")
    _add_body_options(pose)
    return pictures


def _add_marker_commands(sub) -> None:
    """ik and calibrate: a marker capture alone."""
    ik = _command(sub, "ik", help="inverse kinematics of a C3D or TRC capture alone: how well the body fits, its joint "
                                   "angles")
    ik.add_argument("file", help="C3D or TRC file")
    _add_body_options(ik)
    ik.add_argument("--config", help="TOML configuration ([ik])")
    ik.add_argument("--report", required=True, help="JSON report: frames, occluded_fraction, converged_fraction, "
                                                    "poor_fit_frames, too_few_marker_frames, "
                                                    "marker_error_mm {median, p95}, per_marker_error_mm, "
                                                    "marker_set, markers_found, markers_missing, up_axis")
    ik.add_argument("-o", "--output", help="joint angles: .csv (degrees, by joint name; the base in metres in the "
                                           "model's frame, Y up: a Z-up lab's height is base_y), .amc (with its "
                                           ".asf beside it) or .bvh (on that skeleton)")
    ik.add_argument("--asf", help="-o .amc or .bvh: the skeleton the model was made from (default: the bundled "
                                  "86.asf for the shipped model)")

    calibrate = _command(sub, "calibrate", help="fit a body model's marker offsets and segment lengths to a "
                                                 "subject (a static trial or the first seconds of a take)")
    calibrate.add_argument("trial", help="C3D or TRC file")
    calibrate.add_argument("--frames", type=frame_range, help="A:B, the frames to fit (default: all); e.g. 0:1200 "
                                                              "for the first 10 s at 120 Hz")
    _add_body_options(calibrate, subject=False)
    calibrate.add_argument("--static", action="store_true", help="the trial is a standing pose (a static trial): "
                                                                 "legs, spine and neck held toward the model's "
                                                                 "zero pose (calibration.standing_prior_mm_per_deg), "
                                                                 "hips, elbows and wrists placed at Plug-in Gait's "
                                                                 "joint centres when the set has its markers")
    calibrate.add_argument("--config", help="TOML configuration ([calibration], [ik])")
    calibrate.add_argument("-o", "--output", required=True, help="the subject's folder to write (model.urdf, "
                                                                 "markers.toml, calibration.json)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="primctl", description="Online acquisition of motion primitives.",
                                     epilog=EXIT_CODES_TEXT)
    parser.add_argument("--version", action="version", version=f"primctl {__version__}")
    # (each a _Parser too: argparse makes them so; args.command is the command's words, set by _command)
    sub = parser.add_subparsers(dest="command", required=True)
    eval_primitives = _add_learning_commands(sub)
    kb_actions = _add_knowledge_commands(sub)
    _add_retarget_command(sub)
    _add_start_command(sub)
    _add_bus_commands(sub)
    _add_model_commands(sub)
    pictures = _add_show_commands(sub)
    add_naming_commands(kb_actions, pictures, eval_primitives)
    _add_marker_commands(sub)

    demo = _command(sub, "demo", help="learn and evaluate the bundled CMU recordings")
    demo.add_argument("--config", help="TOML configuration")
    demo.add_argument("--output", default="out/demo", help="folder for the report and knowledge base")
    demo.add_argument("--keep", action="store_true", help="continue the demo knowledge base instead of a new one")
    _name_subcommands(parser)
    return parser


def _name_subcommands(parser) -> None:
    """Every subcommand list shown (and named in "required" errors) as its choices, {info,report}, rather than as
    its dest."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            action.metavar = "{" + ",".join(action.choices) + "}"
            for child in action.choices.values():
                _name_subcommands(child)


def _loaded(module: str, name: str):
    """The class `name` of `module` if a command imported that module, else () (matches nothing): an error cannot
    be of a class that was never imported, and cli.py does not import the modules the commands need, so that
    `primctl --help` stays fast."""
    loaded = sys.modules.get(module)
    return getattr(loaded, name, ()) if loaded is not None else ()


def _error_kind(error: BaseException) -> int | None:
    """The exit status of a known error, None for an unexpected one (a bug)."""
    if isinstance(error, (KeyboardInterrupt, Interrupted)):
        return EXIT_INTERRUPTED
    if isinstance(error, (CommandError, _loaded("primctl.sources.markers", "OptionClash"))):
        return EXIT_USAGE
    if isinstance(error, (InputError, _loaded("primctl.mocap.errors", "MocapFormatError"),
                          _loaded("primctl.kinematics.body", "BodyModelError"),
                          _loaded("primctl.kb.reports", "ReportError"),
                          _loaded("primctl.kinematics.markerset", "MarkerSetError"),
                          _loaded("primctl.kinematics.robots", "RobotError"))):
        return EXIT_INPUT
    if isinstance(error, ConfigError):
        return EXIT_SETTINGS
    if isinstance(error, (KnowledgeBaseError, _loaded("primctl.live.controller", "SaveError"))):
        return EXIT_KNOWLEDGE_BASE
    if isinstance(error, (_core.CoreError, LiveError, _loaded("primctl.live.engine_process", "EngineError"))):
        return EXIT_ENGINE
    if isinstance(error, OSError):
        return EXIT_FILE
    return None


def _os_error_text(error: OSError) -> str:
    """'<file>: <reason>' for an operating system error, whichever way it was made."""
    if error.strerror is None:
        return str(error)
    reason = error.strerror
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        reason += " (the disk is full: free some space and run the command again)"
    if error.filename is None:
        return reason
    text = f"{shown(error.filename)}: {reason}"
    return text + (f" (and {shown(error.filename2)})" if error.filename2 is not None else "")


def _error_message(error: BaseException) -> str:
    if isinstance(error, KeyboardInterrupt):
        return "interrupted"
    if isinstance(error, OSError):
        return _os_error_text(error)
    return str(error)


def internal_error_log_folder() -> str:
    """Where the tracebacks of internal errors go: $XDG_STATE_HOME/primctl (default ~/.local/state/primctl)."""
    state = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return os.path.join(state, "primctl")


def _write_internal_error_log(error: BaseException, argv) -> str | None:
    """Writes the traceback of an unexpected error to a new log file; its path, or None if none could be written."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    text = (f"primctl {__version__}, Python {platform.python_version()}, {platform.platform()}\n"
            f"command: primctl {' '.join(shlex.quote(shown(a)) for a in argv)}\n\n"
            + "".join(traceback.format_exception(type(error), error, error.__traceback__)))
    for folder in (internal_error_log_folder(), tempfile.gettempdir()):
        try:
            os.makedirs(folder, exist_ok=True)
            path = os.path.join(folder, f"internal-error-{stamp}-{os.getpid()}.log")
            with open(path, "w", encoding="utf-8", errors="backslashreplace") as handle:
                handle.write(text)
            return path
        except OSError:
            continue
    return None


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line each: 'primctl: warning: ...' (input warnings say the file and what was left out)."""
    input_warning = issubclass(category, _loaded("primctl.mocap.errors", "InputWarning"))
    text = str(message) if input_warning else f"{category.__name__}: {message}"
    try:
        print(f"primctl: warning: {shown(text)}", file=file or sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def _report(line: str) -> None:
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr closed: the exit status still says it
        pass


def main(argv=None) -> int:
    """Runs one command. Every failure ends with one line on stderr, 'primctl: <what went wrong>', and the exit
    status of its kind (EXIT_*); an unexpected one also writes its traceback to a log file and says where.
    Called with `argv` (in the same process: tests) it leaves SIGINT's handler as it found it; the command line
    (argv None) exits with a reported Ctrl-C's further ones still ignored, so that a second one arriving as it
    exits does not end it by the signal instead of with status 130."""
    command_line = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    warnings.showwarning = _show_warning
    try:
        return _run(argv)
    finally:
        if not command_line:
            restore_interrupts()


def _run(argv) -> int:
    try:
        args = build_parser().parse_args(_with_default_subcommand(argv))
        return _handler(args.command)(args)
    except SystemExit:
        raise
    except BaseException as error:  # noqa: BLE001 - the one place every failure ends up
        if isinstance(error, (KeyboardInterrupt, Interrupted)):
            ignore_further_interrupts()
        if isinstance(error, BrokenPipeError):  # `primctl kb info KB | head`: the reader has left, say nothing
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return EXIT_BROKEN_PIPE
        status = _error_kind(error)
        if status is not None:
            _report(f"primctl: {shown(_error_message(error))}")
            return status
        if not isinstance(error, Exception):  # GeneratorExit and the like: not ours to swallow
            raise
        log = _write_internal_error_log(error, argv)
        where = f"details in {log}" if log else "the details could not be written to a log file"
        _report(f"primctl: internal error ({type(error).__name__}); {where}")
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
