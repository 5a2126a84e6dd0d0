"""Two sources of joint frames on one channel at once, as two bridges (or a replay beside a lab's bridge) send
them: the first FRAMES frames of two recordings, numbered from 0 and from OFFSET, one frame of each in turn, at
their rate times SPEED, session 0.

    two_sources.py URL FIRST.amc SECOND.amc FRAMES OFFSET SPEED
"""

import sys
import time

import lcm

from primctl.live.names import DEFAULT_PREFIX, JOINTS_IN
from primctl.live.replay import joint_message
from primctl.sources import open_source


def main():
    url, first, second, frames, offset, speed = sys.argv[1:7]
    frames, offset, speed = int(frames), int(offset), float(speed)
    takes = [open_source(path) for path in (first, second)]
    bus = lcm.LCM(url)
    rate = takes[0].frame_rate
    start = time.monotonic()
    for k in range(frames):
        for take, base in zip(takes, (0, offset)):
            values = take.motion.frames[k] * (3.141592653589793 / 180)
            bus.publish(DEFAULT_PREFIX + JOINTS_IN, joint_message(base + k, int((base + k) * 1e6 / rate),
                                                                  take.channel_names, values))
        delay = start + (k + 1) / (rate * speed) - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    print(f"sent {2 * frames} frames")


if __name__ == "__main__":
    main()
