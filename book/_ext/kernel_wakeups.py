"""Sphinx extension: a missed socket wake-up costs the book build at most a second.

The chapters are executed by nbclient, which waits for each cell's reply with one
asyncio poll of the kernel's shell socket, its timeout the whole cell timeout
(``execute.timeout`` in ``_config.yml``). pyzmq's asyncio poll is woken through the
socket's edge-triggered file descriptor; if that wake-up is missed, the poll returns
only at its timeout, and then finds the reply that had been waiting (pyzmq polls once
more, without waiting, when a poll times out). The chapter then takes the whole cell
timeout longer, with its kernel idle, every output present and no error: what two of
four full builds of chapter 6 showed (610 s, 10 s alone).

This extension replaces the wait of ``jupyter_client``'s asyncio channels by polls of
at most ``SLICE`` seconds up to the same overall timeout (the same ``Empty`` at its
end), so a missed wake-up costs at most ``SLICE``. A message found only when a slice
expired, sent well before that expiry, is a wake-up that was missed: it is
printed, and appended to the file named by the environment variable ``BPTT_WAKEUP_LOG``
if set (``book/build.sh`` reports the count). ``BPTT_WAKEUP_SLICE=0`` keeps one poll for
the whole timeout, as jupyter_client does, and still reports (to measure the stall).
"""
from __future__ import annotations

import datetime
import os
import time
from queue import Empty

from jupyter_client.channels import AsyncZMQSocketChannel

SLICE = 1.0                  # seconds: the longest a missed wake-up can cost (0: no slicing)


def _sent_at(msg):
    """The kernel's send time of ``msg`` as a POSIX time, or None."""
    date = msg.get("header", {}).get("date")
    if isinstance(date, str):
        try:
            date = datetime.datetime.fromisoformat(date.replace("Z", "+00:00"))
        except ValueError:
            return None
    if isinstance(date, datetime.datetime):
        if date.tzinfo is None:
            date = date.replace(tzinfo=datetime.timezone.utc)
        return date.timestamp()
    return None


def _report(channel, msg, waited, lag):
    line = (f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%dT%H:%M:%S}Z missed wake-up: "
            f"{msg.get('msg_type', '?')} on the {getattr(channel, 'channel_name', '?')} channel "
            f"found after a {waited:.2f} s poll, {lag:.2f} s after the kernel sent it\n")
    path = os.environ.get("BPTT_WAKEUP_LOG")
    if path:
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(line)
    print("kernel_wakeups: " + line, end="", flush=True)


async def sliced_get_msg(self, timeout: float | None = None):
    """``AsyncZMQSocketChannel.get_msg`` with its wait cut into polls of <= ``SLICE`` s."""
    assert self.socket is not None
    deadline = None if timeout is None else time.monotonic() + timeout
    while True:
        left = None if deadline is None else max(0.0, deadline - time.monotonic())
        wait = left if SLICE <= 0 else SLICE if left is None else min(SLICE, left)
        t0, w0 = time.monotonic(), time.time()
        ready = await self.socket.poll(None if wait is None else int(wait * 1000))
        waited = time.monotonic() - t0
        if ready:
            msg = await self._recv()
            sent = _sent_at(msg)
            # woken only by the expiry, for a message sent well before it (not a race with it)
            if wait and waited >= 0.95 * wait and sent is not None and sent < w0 + 0.9 * waited:
                _report(self, msg, waited, time.time() - sent)
            return msg
        if deadline is not None and time.monotonic() >= deadline:
            raise Empty


def install(slice_seconds: float | None = None) -> float:
    """Use the sliced wait in this process (``slice_seconds``, default ``BPTT_WAKEUP_SLICE``
    or 1 s; 0: one poll for the whole timeout, still reporting). Returns the slice."""
    global SLICE
    if slice_seconds is None:
        slice_seconds = float(os.environ.get("BPTT_WAKEUP_SLICE", SLICE))
    if not slice_seconds >= 0:
        raise ValueError(f"BPTT_WAKEUP_SLICE must be a number of seconds >= 0, not {slice_seconds}")
    SLICE = slice_seconds
    AsyncZMQSocketChannel.get_msg = sliced_get_msg
    return SLICE


def setup(app):
    install()
    return {"parallel_read_safe": True, "parallel_write_safe": True}
