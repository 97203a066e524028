"""A pseudo-terminal that stands for one USB serial link of the fake board (:mod:`.fake_board`).

It can be unplugged (the pty closed) and replugged (a fresh pty), with a stable symlink
that follows it, like a udev ``/dev/serial/by-id`` name.
"""

from __future__ import annotations

import os
import select
import threading
import tty


class FakePort:
    """One pseudo-terminal. The board holds the master end; the host opens :attr:`path`.

    The board also keeps the slave end open, so the host may open and close
    it freely; :meth:`unplug` closes both ends (the host then gets an I/O
    error, as on a USB unplug). Writes are non-blocking: what does not fit
    in the pty buffer is dropped and counted, like a UART overrun.
    """

    def __init__(self, link_path: str | None = None) -> None:
        self._link_path = link_path
        self._lock = threading.Lock()
        self._master: int | None = None
        self._slave: int | None = None
        self._path = ''
        self.bytes_written = 0
        self.bytes_dropped = 0
        self._open_pty()

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._path = os.ttyname(slave)
        if self._link_path:
            tmp = f'{self._link_path}.tmp{os.getpid()}'
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(self._path, tmp)
            os.replace(tmp, self._link_path)

    @property
    def path(self) -> str:
        """The pty's device path (e.g. ``/dev/pts/7``); changes at each replug."""
        return self._path

    @property
    def link_path(self) -> str | None:
        """The stable symlink to :attr:`path`, if one was asked for."""
        return self._link_path

    @property
    def host_path(self) -> str:
        """What the host should open: the symlink if any, else the device path."""
        return self._link_path or self._path

    @property
    def plugged(self) -> bool:
        return self._master is not None

    def write(self, data: bytes) -> int:
        """Write to the host without blocking; return the bytes written (0 when unplugged)."""
        with self._lock:
            if self._master is None:
                return 0
            try:
                n = os.write(self._master, data)
            except BlockingIOError:
                n = 0
            except OSError:
                n = 0
        self.bytes_written += n
        self.bytes_dropped += len(data) - n
        return n

    def read(self, timeout_s: float) -> bytes:
        """Bytes the host sent, waiting up to ``timeout_s``; ``b''`` if none or unplugged."""
        master = self._master
        if master is None:
            return b''
        try:
            ready, _, _ = select.select([master], [], [], timeout_s)
            if not ready:
                return b''
            return os.read(master, 4096)
        except (BlockingIOError, InterruptedError):
            return b''
        except (OSError, ValueError):
            return b''

    def unplug(self) -> None:
        """Close the pty: the host sees the device vanish."""
        with self._lock:
            for fd in (self._master, self._slave):
                if fd is not None:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
            self._master = self._slave = None

    def replug(self) -> None:
        """Unplug if needed, then open a fresh pty (and re-point the symlink)."""
        self.unplug()
        with self._lock:
            self._open_pty()

    def close(self) -> None:
        """Unplug and remove the symlink."""
        self.unplug()
        if self._link_path and os.path.islink(self._link_path):
            try:
                os.unlink(self._link_path)
            except OSError:
                pass
