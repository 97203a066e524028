"""Finishing a bag's MCAP files off the thread that writes them (no rclpy).

:class:`Fsyncer` runs ``os.fsync`` of the open file in a thread of its own each time the writer
flushes a chunk; :func:`retire_file` finishes a file the bag has split from (its last
``rosbag2`` record, summary and footer, ``fsync``, close) in the thread the writer starts for
it, with CPython's switch interval short meanwhile (:data:`RETIRE_SWITCH_INTERVAL_S`), so that
the writing thread -- in the composed bench, the 1 kHz loop's -- neither waits for the disk nor
long for the GIL.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

from mcap.writer import Writer as McapWriter

#: CPython's switch interval while a split file is finished [s]. Finishing a ten-minute file
#: is tens of ms of Python in the retiring thread; at the default 5 ms every callback of the
#: loop waits up to 5 ms for the GIL, and the callbacks of one sample add up to tens of ms.
#: At 0.5 ms each wait is at most 0.5 ms, and the retire takes longer.
RETIRE_SWITCH_INTERVAL_S = 0.0005


class Fsyncer(threading.Thread):
    """Runs ``os.fsync`` off the writing thread each time it is asked to."""

    def __init__(self, fd: int) -> None:
        super().__init__(name='bag-fsync', daemon=True)
        self._fd = fd
        self._wake = threading.Event()
        self._stopping = False
        self.count = 0
        self.max_s = 0.0

    def request(self) -> None:
        self._wake.set()

    def run(self) -> None:
        while True:
            self._wake.wait()
            self._wake.clear()
            if self._stopping:
                return
            t0 = time.perf_counter()
            try:
                os.fsync(self._fd)
            except OSError:
                return
            self.count += 1
            self.max_s = max(self.max_s, time.perf_counter() - t0)

    def stop(self) -> None:
        self._stopping = True
        self._wake.set()
        self.join()


class _ShortSwitchInterval:
    """``sys.setswitchinterval(RETIRE_SWITCH_INTERVAL_S)`` while any retire runs; the interval
    found before the first is put back after the last (a process that set its own keeps it)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._active = 0
        self._saved_s = 0.0

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        with self._lock:
            if self._active == 0:
                self._saved_s = sys.getswitchinterval()
                sys.setswitchinterval(min(self._saved_s, RETIRE_SWITCH_INTERVAL_S))
            self._active += 1
        try:
            yield
        finally:
            with self._lock:
                self._active -= 1
                if self._active == 0:
                    sys.setswitchinterval(self._saved_s)


_SHORT_SWITCH = _ShortSwitchInterval()


def retire_file(mcap: McapWriter, file: Any, fsyncer: Fsyncer | None, serialized: str) -> None:
    """Finish a file the bag has split from, off the writing thread: its last ``rosbag2``
    metadata record, its summary and footer (``McapWriter.finish``: an index record for every
    chunk, about 40 ms of Python for the 12 000 chunks of ten minutes at 1 kHz, run with the
    short switch interval, :data:`RETIRE_SWITCH_INTERVAL_S`), then ``fsync`` and close (its
    fsync thread stopped first)."""
    with _SHORT_SWITCH.held():
        mcap.add_metadata('rosbag2', {'serialized_metadata': serialized})
        mcap.finish()
    file.flush()
    if fsyncer is not None:
        fsyncer.stop()
    try:
        os.fsync(file.fileno())
    except OSError:
        pass
    file.close()
