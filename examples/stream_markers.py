"""A lab's capture bridge in a few lines: streams the markers of a C3D capture on LCM as primctl's engine listens
for them (`primctl start --source lcm`), the way a bridge from a live SDK (Vicon DataStream, Qualisys RT, NatNet)
would send each frame it gets.

    python examples/stream_markers.py CAPTURE.c3d [--url URL] [--speed 1]

Each frame is one primctl_msgs.marker_frame_t on PRIMCTL_MARKERS: the markers' names as the capture labels them,
their positions in metres in the lab's own axes (`start --up-axis z` turns a Z-up lab's into the model's frame),
valid false where the marker is hidden, the frame's number and capture time, session 0 (a source outside
primctl's sessions). Names the engine's marker set spells otherwise are renamed by `start --label-map`.
Only lcm, numpy, the c3d reader and the generated message types are used: nothing of primctl's own code.
"""

import argparse
import time

import c3d
import lcm
import numpy as np
from primctl_msgs import marker_frame_t

METRES = {"mm": 0.001, "cm": 0.01, "m": 1.0}


def speed(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):  # (also NaN)
        raise argparse.ArgumentTypeError(f"more than 0, got {text}")
    return value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("capture", help="C3D file")
    parser.add_argument("--url", default="", help="LCM URL (default: LCM's)")
    parser.add_argument("--channel", default="PRIMCTL_MARKERS")
    parser.add_argument("--speed", type=speed, default=1.0, help="1: the capture's rate, 2: twice as fast")
    args = parser.parse_args()

    with open(args.capture, "rb") as handle:
        reader = c3d.Reader(handle)
        names = [label.strip() for label in reader.point_labels]
        unit = reader.get("POINT:UNITS").string_value.strip().lower()
        scale = METRES.get(unit, 0.001)
        rate = float(reader.point_rate)
        # A sample is seen unless its residual is negative or it sits at exactly (0, 0, 0), as some exporters
        # write a gap.
        frames = [(points[:, :3] * scale, (points[:, 3] >= 0) & np.any(points[:, :3] != 0, axis=1))
                  for _, points, _ in reader.read_frames()]

    bus = lcm.LCM(args.url)
    started, first_utime = time.monotonic(), int(time.time() * 1e6)
    for number, (positions, seen) in enumerate(frames):
        message = marker_frame_t()
        message.utime = first_utime + int(number * 1e6 / rate)  # when the frame was captured, at the capture's rate
        message.session = 0
        message.frame = number
        message.num_markers = len(names)
        message.names = names
        message.positions = [[float(v) for v in row] for row in np.where(seen[:, None], positions, 0.0)]
        message.valid = [bool(v) for v in seen]
        bus.publish(args.channel, message.encode())
        # (keep the capture's rate: sleep until this frame's time)
        delay = started + (number + 1) / (rate * args.speed) - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    print(f"sent {len(frames)} frames of {len(names)} markers at {rate * args.speed:g} Hz on {args.channel}")


if __name__ == "__main__":
    main()
