"""What a robot's program hears from primctl's engine: the segments it cuts, the primitives it forms and
recognizes (while the motion goes on and when it ends) and the likeliest next ones, from LCM.

    python examples/listen_events.py [--url URL] [--seconds S]

Subscribes to PRIMCTL_SEGMENT, _PRIMITIVE, _RECOGNITION and _PREDICTION (docs/live.md lists their fields) and
prints one line per event until Ctrl-C or --seconds. Only lcm and the generated message types are used.
"""

import argparse
import signal
import time

import lcm
from primctl_msgs import prediction_event_t, primitive_event_t, recognition_event_t, segment_event_t


def seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0:  # (also NaN)
        raise argparse.ArgumentTypeError(f"more than 0, got {text}")
    return value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", default="", help="LCM URL (default: LCM's)")
    parser.add_argument("--seconds", type=seconds, help="stop after this long, more than 0 (default: at Ctrl-C)")
    args = parser.parse_args()
    counts = {"segments": 0, "formed": 0, "recognized": 0, "recognizing": 0, "predictions": 0}

    def segment(channel, data):
        m = segment_event_t.decode(data)
        counts["segments"] += 1
        placed = f"primitive {m.node}" if m.node else "no primitive yet"
        print(f"segment {m.segment}: frames {m.start_frame}-{m.end_frame} -> {placed}"
              + (" (recognized)" if m.recognized else ""), flush=True)

    def primitive(channel, data):
        m = primitive_event_t.decode(data)
        formed = m.kind == primitive_event_t.FORMED
        counts["formed" if formed else "recognized"] += 1
        print(f"{'new primitive' if formed else 'recognized'} {m.node}", flush=True)

    def recognition(channel, data):
        m = recognition_event_t.decode(data)
        counts["recognizing"] += 1
        print(f"recognizing {m.node} ({m.probability:.2f}) at frame {m.frame}", flush=True)

    def prediction(channel, data):
        m = prediction_event_t.decode(data)
        counts["predictions"] += 1
        likely = "".join(f" {n} ({p:.2f})" for n, p in zip(m.next_nodes, m.probabilities))
        print(f"next after primitive {m.from_node}:{likely}", flush=True)

    bus = lcm.LCM(args.url)
    for channel, handler in (("PRIMCTL_SEGMENT", segment), ("PRIMCTL_PRIMITIVE", primitive),
                             ("PRIMCTL_RECOGNITION", recognition), ("PRIMCTL_PREDICTION", prediction)):
        bus.subscribe(channel, handler)
    stopping = []
    signal.signal(signal.SIGINT, lambda *_: stopping.append(True))
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(True))
    end = None if args.seconds is None else time.monotonic() + args.seconds
    while not stopping and (end is None or time.monotonic() < end):
        try:
            bus.handle_timeout(100)
        except OSError:  # (a signal interrupting LCM's wait)
            continue
    print("heard " + ", ".join(f"{count} {kind}" for kind, count in counts.items()), flush=True)


if __name__ == "__main__":
    main()
