"""Runs inside a private network namespace (see test_record.py): starts a real `primctl record`, publishes
`count` messages on the bus once it says it records (commands of primctl's own type and as many undecodable
packets on a second channel), then ends it with the signal named and prints a JSON summary: its exit status,
what it wrote on stderr and how many messages were published.

    record_signal.py OUTPUT.mcap SIGNAL COUNT [HOLE]

With HOLE (a segment number), segment events 0 to COUNT - 1 of one session are published too, but for HOLE (an
event lost on the bus)."""

import json
import signal
import subprocess
import sys
import time

import lcm

import primctl_msgs
from primctl.live.netns import TEST_URL
from primctl.live.replay import command_message


def main():
    output, signal_name, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
    hole = int(sys.argv[4]) if len(sys.argv) > 4 else None
    recorder = subprocess.Popen([sys.executable, "-m", "primctl.cli", "record", "-o", output, "--url", TEST_URL],
                                stderr=subprocess.PIPE, text=True)
    first_line = recorder.stderr.readline()  # written once it is subscribed
    bus = lcm.LCM(TEST_URL)
    for k in range(count):
        bus.publish("PRIMCTL_COMMAND", command_message("status", session=k + 1))
        bus.publish("SOMEONE_ELSES", b"not an LCM type of primctl %d" % k)
        if hole is not None and k != hole:
            segment = primctl_msgs.segment_event_t()
            segment.session, segment.segment, segment.start_frame, segment.end_frame = 2 ** 62 + 1, k, k, k + 1
            bus.publish("PRIMCTL_SEGMENT", segment.encode())
        time.sleep(0.002)
    time.sleep(1.0)  # UDP on loopback: what was sent has arrived
    recorder.send_signal(getattr(signal, signal_name))
    try:
        _, rest = recorder.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        recorder.kill()
        _, rest = recorder.communicate()
        rest += "\n(did not end within 60 s of the signal: killed)"
    print(json.dumps({"exit": recorder.returncode, "stderr": first_line + rest, "published": count}))


if __name__ == "__main__":
    main()
