"""Build the acquisition-board firmware once per test session: ``make -C firmware``.

That one command builds the AVR image (and checks it fits the part), the
host test shell of the core and the simavr harness.
"""

from __future__ import annotations

import functools
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from .repo import REPO as ROOT

FIRMWARE = ROOT / 'firmware'
BUILD = FIRMWARE / 'build'


@dataclass(frozen=True)
class FirmwareBuild:
    elf: Path
    hex: Path
    core_shell: Path
    sim: Path
    flash_bytes: int
    ram_bytes: int
    flash_limit: int
    ram_limit: int
    output: str


@functools.lru_cache(maxsize=1)
def build_firmware() -> FirmwareBuild:
    missing = [tool for tool in ('avr-gcc', 'avr-objcopy', 'avr-size', 'make', 'cc')
               if shutil.which(tool) is None]
    assert not missing, f'{missing} not found: run scripts/setup.sh (installs gcc-avr, ' \
                        'avr-libc, binutils-avr, libsimavr-dev)'
    proc = subprocess.run(['make', '-C', str(FIRMWARE), 'all'], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, f'make -C firmware failed:\n{proc.stdout}\n{proc.stderr}'
    flash = re.search(r'^flash: (\d+) bytes \(\S+ of (\d+)\)', proc.stdout, re.M)
    ram = re.search(r'^ram: (\d+) bytes \(\S+ of (\d+)\)', proc.stdout, re.M)
    assert flash and ram, proc.stdout
    return FirmwareBuild(
        elf=BUILD / 'deap_board.elf', hex=BUILD / 'deap_board.hex',
        core_shell=BUILD / 'core_shell', sim=BUILD / 'deap_sim',
        flash_bytes=int(flash.group(1)), flash_limit=int(flash.group(2)),
        ram_bytes=int(ram.group(1)), ram_limit=int(ram.group(2)), output=proc.stdout)
