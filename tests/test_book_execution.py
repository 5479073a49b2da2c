"""The book build's bound on a missed socket wake-up (book/_ext/kernel_wakeups.py).

nbclient waits for a cell's reply with one poll whose timeout is the whole cell timeout; a
poll whose wake-up is missed returns only at that timeout, with the reply that was waiting.
The sliced wait must return such a reply within one slice of its arrival, keep the overall
timeout (Empty at its end, not before), and report the missed wake-up. Run on a virtual
clock: a poll that misses its wake-up, as pyzmq's does, returns only when its timeout
expires, and then finds what arrived.
"""
import asyncio
import datetime
import os
import sys
from queue import Empty

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "book", "_ext"))
import kernel_wakeups  # noqa: E402


class Clock:
    def __init__(self):
        self.now = 1000.0

    def monotonic(self):
        return self.now

    def time(self):
        return self.now


class Socket:
    """Delivers one message at ``arrive`` (virtual s); ``missed``: the poll is woken only by
    its timeout, else at the arrival."""

    def __init__(self, clock, arrive, missed):
        self.clock, self.arrive, self.missed, self.polls = clock, arrive, missed, []

    async def poll(self, timeout_ms):
        self.polls.append(timeout_ms)
        end = self.clock.now + (1e9 if timeout_ms is None else timeout_ms / 1000)
        if not self.missed and self.arrive <= end:
            self.clock.now = max(self.clock.now, self.arrive)
            return 1
        self.clock.now = end
        return int(self.arrive <= self.clock.now)


class Channel:
    channel_name = "shell"
    get_msg = kernel_wakeups.sliced_get_msg

    def __init__(self, socket):
        self.socket = socket

    async def _recv(self):
        sent = datetime.datetime.fromtimestamp(self.socket.arrive, datetime.timezone.utc)
        return {"msg_type": "execute_reply", "header": {"date": sent}}


@pytest.fixture
def clock(monkeypatch, tmp_path):
    c = Clock()
    monkeypatch.setattr(kernel_wakeups, "time", c)
    monkeypatch.setattr(kernel_wakeups, "SLICE", 1.0)
    monkeypatch.setenv("BPTT_WAKEUP_LOG", str(tmp_path / "wakeups.log"))
    return c


def _get(channel, timeout):
    return asyncio.run(channel.get_msg(timeout=timeout))


def _log(tmp_path):
    p = tmp_path / "wakeups.log"
    return p.read_text().splitlines() if p.exists() else []


@pytest.mark.parametrize("timeout", [600.0, None])
def test_missed_wakeup_costs_at_most_one_slice(clock, tmp_path, timeout):
    start = clock.now
    ch = Channel(Socket(clock, arrive=start + 10.3, missed=True))
    msg = _get(ch, timeout)
    assert msg["msg_type"] == "execute_reply"
    assert start + 10.3 <= clock.now <= start + 10.3 + kernel_wakeups.SLICE
    log = _log(tmp_path)
    assert len(log) == 1 and "missed wake-up: execute_reply on the shell channel" in log[0]


def test_one_poll_for_the_whole_timeout_waits_it_all(clock, tmp_path, monkeypatch):
    """BPTT_WAKEUP_SLICE=0 (jupyter_client's single poll): the stall, reported."""
    monkeypatch.setattr(kernel_wakeups, "SLICE", 0.0)
    start = clock.now
    ch = Channel(Socket(clock, arrive=start + 10.3, missed=True))
    _get(ch, 600.0)
    assert clock.now == start + 600.0 and ch.socket.polls == [600000]
    assert len(_log(tmp_path)) == 1


def test_woken_poll_returns_at_the_arrival_and_reports_nothing(clock, tmp_path):
    start = clock.now
    ch = Channel(Socket(clock, arrive=start + 10.3, missed=False))
    _get(ch, 600.0)
    assert clock.now == start + 10.3 and _log(tmp_path) == []


def test_overall_timeout_kept(clock, tmp_path):
    start = clock.now
    ch = Channel(Socket(clock, arrive=start + 1e6, missed=True))
    with pytest.raises(Empty):
        _get(ch, 7.5)
    assert clock.now == start + 7.5
    assert max(ch.socket.polls) <= 1000 and len(ch.socket.polls) == 8
    assert _log(tmp_path) == []


def test_zero_timeout_polls_once(clock):
    ch = Channel(Socket(clock, arrive=clock.now + 5.0, missed=True))
    with pytest.raises(Empty):
        _get(ch, 0)
    assert ch.socket.polls == [0]


def test_installed_on_jupyter_clients_channels(monkeypatch):
    from jupyter_client.channels import AsyncZMQSocketChannel
    monkeypatch.setattr(AsyncZMQSocketChannel, "get_msg", AsyncZMQSocketChannel.get_msg)
    monkeypatch.setattr(kernel_wakeups, "SLICE", kernel_wakeups.SLICE)
    monkeypatch.delenv("BPTT_WAKEUP_SLICE", raising=False)
    assert kernel_wakeups.install() == 1.0
    assert AsyncZMQSocketChannel.get_msg is kernel_wakeups.sliced_get_msg
    with pytest.raises(ValueError, match="^BPTT_WAKEUP_SLICE must be a number of seconds >= 0"):
        kernel_wakeups.install(-1.0)
