"""The UDP receive buffer of primctl's LCMs: a message is a burst of fragments, and the kernel's default buffer
(208 KB) drops those of a large one (a state message, a full snapshot) whenever the receiving thread is late."""

import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from primctl.live.netns import TEST_URL, in_namespace
from primctl.live.receive_buffer import RECEIVE_BUFFER, kernel_limit, receiving_url, small_buffer_note


def test_a_udpm_url_asks_for_the_receive_buffer_the_kernel_gives(monkeypatch):
    monkeypatch.delenv("LCM_DEFAULT_URL", raising=False)
    assert receiving_url(TEST_URL, limit=8 << 20) == f"{TEST_URL}&recv_buf_size={RECEIVE_BUFFER}"
    assert receiving_url(TEST_URL, limit=212992) == f"{TEST_URL}&recv_buf_size=212992"  # no more than it gives
    assert receiving_url("udpm://239.255.76.67:7667", limit=8 << 20) == \
        f"udpm://239.255.76.67:7667?recv_buf_size={RECEIVE_BUFFER}"
    # LCM's default, or the one the environment names, when the URL is empty
    assert receiving_url("", limit=8 << 20) == f"udpm://239.255.76.67:7667?ttl=0&recv_buf_size={RECEIVE_BUFFER}"
    monkeypatch.setenv("LCM_DEFAULT_URL", "udpm://239.255.76.68:7668?ttl=0")
    assert receiving_url("", limit=8 << 20) == f"udpm://239.255.76.68:7668?ttl=0&recv_buf_size={RECEIVE_BUFFER}"
    # the user's own buffer, and other providers, as given
    assert receiving_url(f"{TEST_URL}&recv_buf_size=65536", limit=8 << 20) == f"{TEST_URL}&recv_buf_size=65536"
    for url in ("memq://", "file:///tmp/a.log?mode=r", "tcpq://127.0.0.1:7700"):
        assert receiving_url(url, limit=8 << 20) == url


def test_the_kernel_s_limit_is_read_and_a_small_one_is_said(tmp_path):
    limit = tmp_path / "rmem_max"
    limit.write_text("212992\n")
    assert kernel_limit(str(limit)) == 212992
    assert kernel_limit(str(tmp_path / "missing")) is None
    note = small_buffer_note(212992)
    assert note is not None and "208 KB" in note and "net.core.rmem_max" in note
    assert small_buffer_note(RECEIVE_BUFFER) is None


BURST = textwrap.dedent("""
    import sys, threading, time
    import lcm
    from primctl.live.receive_buffer import receiving_url
    url = receiving_url(sys.argv[1]) if sys.argv[2] == "primctl" else sys.argv[1]
    got = []
    receiver = lcm.LCM(url)
    receiver.subscribe("BURST", lambda channel, data: got.append(len(data)))
    stop = threading.Event()
    def listen():
        while not stop.is_set():
            receiver.handle_timeout(50)
            time.sleep(0.2)  # a listener busy with what it received (the controller saves each state message)
    threading.Thread(target=listen, daemon=True).start()
    sender = lcm.LCM(sys.argv[1])
    for _ in range(5):
        sender.publish("BURST", bytes(1_000_000))
    deadline = time.monotonic() + 10
    while len(got) < 5 and time.monotonic() < deadline:
        time.sleep(0.05)
    stop.set()
    print(len(got))
""")


def test_messages_of_a_megabyte_sent_in_a_burst_all_arrive():
    """Five state messages of 1 MB published back to back, to a listener that takes 0.2 s over each: with the
    kernel's default buffer one arrives (the fragments of the others overflow it), with primctl's all five."""
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    limit = kernel_limit()
    if limit is None or limit < RECEIVE_BUFFER:
        pytest.skip(f"the kernel gives a socket {limit} bytes at most (net.core.rmem_max), not 5 MB of fragments")
    result = subprocess.run(in_namespace([sys.executable, "-c", BURST, TEST_URL, "primctl"]), capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split()[-1] == "5", result.stdout + result.stderr
