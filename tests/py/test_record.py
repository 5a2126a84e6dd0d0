"""`primctl record` (commands/bus.py, live/recorder.py) ended by a signal, as the README's `record ... &` is:
a real process on UDP multicast inside a private network namespace, its MCAP file read back with the mcap
library."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

import primctl_msgs

from primctl.live.netns import in_namespace

HELPER = Path(__file__).parent / "helpers" / "record_signal.py"


def record_until_signal(output, signal_name, count):
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    result = subprocess.run(in_namespace([sys.executable, HELPER, output, signal_name, count]),
                            capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def summary_counts(path):
    """Messages per topic, from the summary section (which an MCAP cut short has not)."""
    with open(path, "rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None, f"{path} has no summary section"
    topics = {channel.id: channel.topic for channel in summary.channels.values()}
    counts = {topics[i]: n for i, n in summary.statistics.channel_message_counts.items()}
    assert sum(counts.values()) == summary.statistics.message_count
    return counts


@pytest.mark.parametrize("signal_name", ["SIGINT", "SIGTERM"])
def test_record_ends_on_a_signal_with_every_message_in_a_complete_mcap(tmp_path, signal_name):
    output = tmp_path / "take.mcap"
    run = record_until_signal(output, signal_name, 200)
    assert run["exit"] == 0, run["stderr"]
    assert "Traceback" not in run["stderr"] and "Error" not in run["stderr"], run["stderr"]
    assert f"wrote {output}: 400 messages on 2 channels" in run["stderr"], run["stderr"]
    # Each channel once, raw LCM (commands get no Foxglove channel), and the body's URDF; every message read back.
    assert summary_counts(output) == {"PRIMCTL_COMMAND": 200, "SOMEONE_ELSES": 200, "/robot_description": 1}
    with open(output, "rb") as handle:
        sessions = [primctl_msgs.command_t.decode(message.data).session
                    for _, channel, message in make_reader(handle).iter_messages(topics=["PRIMCTL_COMMAND"])]
    assert sessions == list(range(1, 201))
    assert [p.name for p in tmp_path.iterdir()] == ["take.mcap"]  # no temporary file left


@pytest.mark.parametrize("signal_name", ["SIGINT", "SIGTERM"])
def test_record_on_an_idle_bus_writes_a_valid_mcap_without_messages(tmp_path, signal_name):
    output = tmp_path / "idle.mcap"
    run = record_until_signal(output, signal_name, 0)
    assert run["exit"] == 0, run["stderr"]
    assert f"wrote {output}: 0 messages on 0 channels" in run["stderr"], run["stderr"]
    assert summary_counts(output) == {"/robot_description": 1}  # (the body the file's transforms would be of)
