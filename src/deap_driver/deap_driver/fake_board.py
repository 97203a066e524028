"""A fake acquisition board on pseudo-terminals, for tests and for trying the serial backends.

It speaks the protocol of `deap_driver.protocol` on two ptys, one per link:

* :class:`FakeLoadCell` streams ``t_us,raw_counts`` lines at a configurable
  rate (or writes exactly the lines a test asks for), with injectable
  faults: garbage bytes, truncated lines, out-of-order stamps, too-long
  lines, and unplugging (closing the pty);
* :class:`FakeAmplifier` runs :class:`BoardCore`, the firmware core's
  amplifier link in Python (``V``/``E``/``R`` commands, latched faults, the
  board watchdog, the over-current and over-voltage trips, the slew limit, the
  state in every ``M`` line), on a pty in real time; Eq. 12 gives the high
  voltage it reports, and it sends ``F`` fault lines on demand. It logs every
  command it received, so tests can check what the host sent.

Each pty can be given a stable symlink (like a udev ``/dev/serial/by-id``
name) that :meth:`FakePort.replug` re-points to a fresh pty, so the host's
reconnection can be tested.

Command line::

    python -m deap_driver.fake_board --link-dir /tmp/deap_board --rate-hz 1000

prints the device paths and runs until Ctrl-C; ``--help`` lists the options
(force profile, fault injection, unplug/replug).

This module holds :class:`FakeBoard` (both links) and the command line, and re-exports
the parts it is made of: :mod:`.fake_port`, :mod:`.fake_load_cell`, :mod:`.board_core`
and :mod:`.fake_amplifier`.
"""


from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from deap_driver.board_core import FIRMWARE_VERSION, BoardCore, BoardLimits
from deap_driver.fake_amplifier import AmplifierModel, AmplifierState, FakeAmplifier, ReceivedCommand
from deap_driver.fake_load_cell import FAULT_KINDS, FakeLoadCell, LoadCellCalibration
from deap_driver.fake_port import FakePort


@dataclass
class FakeBoard:
    """Both links of the fake board; use as a context manager."""

    link_dir: str | None = None
    with_checksum: bool = False
    monitor_rate_hz: float = 100.0
    watchdog_s: float = 0.5
    #: send the banner to each host that opens the amplifier port (as a board that restarts then)
    announce_on_open: bool = False
    load_cell: FakeLoadCell = field(init=False)
    amplifier: FakeAmplifier = field(init=False)

    def __post_init__(self) -> None:
        lc_link = amp_link = None
        if self.link_dir:
            os.makedirs(self.link_dir, exist_ok=True)
            lc_link = os.path.join(self.link_dir, 'load_cell')
            amp_link = os.path.join(self.link_dir, 'hv_amplifier')
        self.load_cell = FakeLoadCell(lc_link, with_checksum=self.with_checksum)
        self.amplifier = FakeAmplifier(amp_link, monitor_rate_hz=self.monitor_rate_hz,
                                       watchdog_s=self.watchdog_s,
                                       with_checksum=self.with_checksum,
                                       announce_on_open=self.announce_on_open)

    def close(self) -> None:
        self.load_cell.close()
        self.amplifier.close()

    def __enter__(self) -> FakeBoard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='python -m deap_driver.fake_board',
        description='Fake DEAP acquisition board on two pseudo-terminals (load-cell and '
                    'HV-amplifier links; protocol in deap_driver.protocol). Prints the '
                    'device paths, then serves until Ctrl-C.')
    parser.add_argument('--link-dir', help='create stable symlinks load_cell and hv_amplifier '
                        'in this folder (re-pointed at each replug)')
    parser.add_argument('--rate-hz', type=float, default=1000.0,
                        help='load-cell sample rate [Hz] (default 1000)')
    parser.add_argument('--force-n', type=float, default=1.0,
                        help='constant force on the load cell [N] (default 1.0)')
    parser.add_argument('--sine-amplitude-n', type=float, default=0.0,
                        help='amplitude of a sine added to the force [N]')
    parser.add_argument('--sine-hz', type=float, default=1.0, help='frequency of that sine [Hz]')
    parser.add_argument('--noise-counts', type=float, default=0.0,
                        help='standard deviation of Gaussian noise on the ADC counts')
    parser.add_argument('--checksum', action='store_true', help='append *HH checksums')
    for kind in FAULT_KINDS:
        parser.add_argument(f'--{kind.replace("_", "-")}-every', type=int, default=0,
                            metavar='N', help=f'inject a {kind} fault every N lines')
    parser.add_argument('--unplug-after', type=float, default=0.0, metavar='S',
                        help='close both ptys after S seconds (0 = never)')
    parser.add_argument('--replug-after', type=float, default=0.0, metavar='S',
                        help='reopen them S seconds after the unplug (needs --link-dir)')
    parser.add_argument('--duration', type=float, default=0.0, metavar='S',
                        help='exit after S seconds (0 = run until Ctrl-C)')
    parser.add_argument('--monitor-rate-hz', type=float, default=100.0,
                        help='rate of M lines on the amplifier link [Hz]')
    parser.add_argument('--watchdog-s', type=float, default=0.5,
                        help='board watchdog: no V line for this long zeroes the output')
    parser.add_argument('--announce-on-open', action='store_true',
                        help="send the banner to each host that opens the amplifier port, as an Arduino "
                             "Mega does (it restarts when its port opens); default: at start only")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    amplitude, sine_hz, force = args.sine_amplitude_n, args.sine_hz, args.force_n

    def force_fn(t_s: float) -> float:
        return force + amplitude * math.sin(2.0 * math.pi * sine_hz * t_s)

    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with FakeBoard(link_dir=args.link_dir, with_checksum=args.checksum,
                   monitor_rate_hz=args.monitor_rate_hz, watchdog_s=args.watchdog_s,
                   announce_on_open=args.announce_on_open) as board:
        fault_every = {kind: getattr(args, f'{kind}_every') for kind in FAULT_KINDS}
        board.load_cell.start_streaming(args.rate_hz, force_fn, noise_counts=args.noise_counts,
                                        fault_every=fault_every)
        print(f'load_cell: {board.load_cell.port.host_path} ({board.load_cell.port.path})',
              flush=True)
        print(f'hv_amplifier: {board.amplifier.port.host_path} ({board.amplifier.port.path})',
              flush=True)
        start = time.monotonic()
        unplugged = False
        while not stop.is_set():
            elapsed = time.monotonic() - start
            if args.duration and elapsed >= args.duration:
                break
            if args.unplug_after and not unplugged and elapsed >= args.unplug_after:
                board.load_cell.port.unplug()
                board.amplifier.port.unplug()
                unplugged = True
                print('unplugged', flush=True)
            if (unplugged and args.replug_after
                    and elapsed >= args.unplug_after + args.replug_after):
                board.load_cell.port.replug()
                board.amplifier.port.replug()
                unplugged = False
                args.unplug_after = 0.0
                print(f'replugged: load_cell {board.load_cell.port.path}, '
                      f'hv_amplifier {board.amplifier.port.path}', flush=True)
            stop.wait(0.05)
        state = board.amplifier.state
        print(f'sent {board.load_cell.lines_sent} load-cell lines '
              f'({board.load_cell.faults_sent} faults); amplifier enabled={state.enabled} '
              f'V_sig={state.millivolts} mV', flush=True)
    return 0


__all__ = [
    'FAULT_KINDS', 'FIRMWARE_VERSION', 'AmplifierModel', 'AmplifierState', 'BoardCore', 'BoardLimits',
    'FakeAmplifier', 'FakeBoard', 'FakeLoadCell', 'FakePort', 'LoadCellCalibration', 'ReceivedCommand', 'main',
]


if __name__ == '__main__':
    sys.exit(main())

