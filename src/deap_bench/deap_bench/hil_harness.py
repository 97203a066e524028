"""The firmware in simavr, in plant mode, and the thread that answers its plant steps (no ROS).

:class:`Harness` starts ``firmware/sim/deap_sim.c``'s binary on the built image with its two
UARTs on ptys (``load_cell`` and ``hv_amplifier`` in a folder) and, in a thread of its own,
answers each ``t=<us> plant <code> <enable>`` request with one step of a
:class:`deap_bench.hil_plant.BoardPlant`; the MCU waits for it, so the plant runs on the MCU's
clock. The board's fault lines are printed as they are sent.
"""

from __future__ import annotations

import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from deap_bench.hil_plant import BoardPlant
from deap_driver.protocol_lines import FaultLine, parse_amplifier_line


def _fault_words(wire: str) -> str:
    """A board's ``F`` line as words: ``F WD no V command ...*19`` -> ``WD (no V command ...)``."""
    parsed = parse_amplifier_line(wire.encode('ascii', 'replace'))
    if isinstance(parsed, FaultLine):
        return f'{parsed.code} ({parsed.text})' if parsed.text else parsed.code
    return repr(wire)


def find_firmware(given: str | None) -> Path | None:
    """The firmware folder: ``given``, else the checkout's, else one above the current directory."""
    if given:
        return Path(given)
    candidates = [Path(__file__).resolve().parents[i] / 'firmware' for i in range(1, 6)]
    here = Path.cwd().resolve()
    candidates += [folder / 'firmware' for folder in (here, *here.parents)]
    return next((c for c in candidates if (c / 'sim' / 'deap_sim.c').is_file()), None)


def build_firmware(folder: Path) -> tuple[Path, Path] | str:
    """``make -C folder image sim``: the image and the harness, or the reason it failed."""
    try:
        proc = subprocess.run(['make', '-C', str(folder), 'image', 'sim'], capture_output=True, text=True,
                              timeout=300)
    except FileNotFoundError:
        return 'make is not installed (scripts/setup.sh installs the firmware toolchain)'
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ['']
        return (f'make -C {folder} image sim failed ({tail[0]}); the firmware needs gcc-avr, avr-libc '
                'and libsimavr-dev (scripts/setup.sh installs them)')
    return folder / 'build' / 'deap_board.elf', folder / 'build' / 'deap_sim'


class Harness:
    """The simavr harness in plant mode, with the thread that answers its plant requests."""

    def __init__(self, sim: Path, elf: Path, link_dir: Path, plant: BoardPlant, speed: float, *,
                 on_step: Callable[[BoardPlant], None] | None = None) -> None:
        self.load_cell_port = str(link_dir / 'load_cell')
        self.amplifier_port = str(link_dir / 'hv_amplifier')
        self.plant = plant
        self._on_step = on_step
        self._reset = threading.Event()
        self._stdin_lock = threading.Lock()   # the answers and the commands share the pipe
        self.proc = subprocess.Popen(
            [str(sim), str(elf), self.load_cell_port, self.amplifier_port, repr(float(speed)), 'plant'],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
            start_new_session=True)
        self.ready = threading.Event()
        self.ended = threading.Event()
        self.failure = ''
        self._thread = threading.Thread(target=self._serve, name='hil-plant', daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        stdin, stdout = self.proc.stdin, self.proc.stdout
        assert stdin is not None and stdout is not None
        try:
            for line in stdout:
                if ' plant ' in line:
                    if self._reset.is_set():
                        self._reset.clear()
                        self.plant.plant.reset()
                    answer = self.plant.answer(line)
                    with self._stdin_lock:
                        stdin.write(answer)
                        stdin.flush()
                    if self._on_step is not None:
                        self._on_step(self.plant)
                elif line.startswith('ready '):
                    self.ready.set()
                elif ' unplugged ' in line:
                    link = 'load-cell' if line.split()[-1] == '0' else 'amplifier'
                    print(f"hil: the board's {link} link was unplugged", file=sys.stderr, flush=True)
                elif ' corrupted ' in line or ' dropped ' in line:
                    print(f"hil: the amplifier link {line.split(' ', 1)[1].strip()}", file=sys.stderr, flush=True)
                elif ' board F ' in line:
                    print(f'hil: the board faulted: {_fault_words(line.split(" board ", 1)[1].strip())}',
                          file=sys.stderr, flush=True)
                elif not line.startswith(('t=', 'Loaded ')):    # simavr's own loader lines aside
                    print(f'hil: harness: {line.rstrip()}', file=sys.stderr, flush=True)
        except (BrokenPipeError, ValueError, OSError) as exc:
            self.failure = f'{type(exc).__name__}: {exc}'
        finally:
            self.ended.set()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def send(self, command: str) -> None:
        """A control line to the harness (``unplug 1``, ``corrupt F 2 0``, ``drop MF``)."""
        assert self.proc.stdin is not None
        with self._stdin_lock:
            self.proc.stdin.write(command + '\n')
            self.proc.stdin.flush()

    def reset_plant(self) -> None:
        """A new film: the plant is reset before its next step (in the thread that steps it)."""
        self._reset.set()

    def close(self) -> int:
        """Quit the harness (its ptys go away) and return its exit code."""
        if self.alive():
            try:
                self.send('quit')
                assert self.proc.stdin is not None
                self.proc.stdin.close()
            except (BrokenPipeError, OSError, ValueError):
                pass
            try:
                return self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        return self.proc.wait()
