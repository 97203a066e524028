"""Every node's parameters as Markdown tables: the generated part of docs/topics-and-parameters.md.

    scripts/in-env python tools/param_table.py            # print the tables
    scripts/in-env python tools/param_table.py --write    # rewrite them in the page, between the markers
    scripts/in-env python tools/param_table.py --check    # exit 1 if the page and the code disagree

tests/test_docs.py runs the check.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from deap_control import controller_node
from deap_control.settings import CONTROLLER_PARAMS
from deap_driver import hv_amplifier_node, load_cell_node
from deap_driver.hv_safety import HV_SAFETY_PARAMS
from deap_driver.load_cell_logic import LOAD_CELL_PARAMS
from deap_sim import plant_node

#: The page the tables live in, and the markers around them.
PAGE = Path(__file__).resolve().parents[1] / 'docs' / 'topics-and-parameters.md'
BEGIN = '<!-- BEGIN tools/param_table.py -->'
END = '<!-- END tools/param_table.py -->'

NODES = {
    'plant (deap_sim)': plant_node.NODE_PARAMS + plant_node.model_param_specs(),
    'load_cell (deap_driver)': load_cell_node.NODE_PARAMS + LOAD_CELL_PARAMS
    + load_cell_node._serial_specs(),
    'hv_amplifier (deap_driver)': hv_amplifier_node.NODE_PARAMS + HV_SAFETY_PARAMS
    + hv_amplifier_node._serial_specs(),
    'force_controller (deap_control)': controller_node.NODE_PARAMS + CONTROLLER_PARAMS,
}


def _range(spec) -> str:
    if spec.choices:
        return ' \\| '.join(spec.choices)
    if spec.min is None and spec.max is None:
        return ''
    lo = '' if spec.min is None else f'{spec.min:g}'
    hi = '' if spec.max is None else f'{spec.max:g}'
    return f'{lo} … {hi}'


def _default(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return f'{value:g}'
    if isinstance(value, str):
        return f"'{value}'" if value else "''"
    return str(value)


def tables() -> str:
    """The four nodes' tables, one ``###`` heading each."""
    out = []
    for title, specs in NODES.items():
        out.append(f'### {title}\n')
        out.append('| parameter | default | unit | range | live | meaning |')
        out.append('| --- | --- | --- | --- | --- | --- |')
        for spec in specs:
            description = spec.description.replace('|', '\\|')
            out.append(f'| `{spec.name}` | {_default(spec.default)} | {spec.unit} | '
                       f'{_range(spec)} | {"no" if spec.read_only else "yes"} | {description} |')
        out.append('')
    return '\n'.join(out)


def page_with_tables(text: str, generated: str) -> str:
    """``text`` with what lies between :data:`BEGIN` and :data:`END` replaced by ``generated``.

    Raises:
        ValueError: the markers are missing, repeated or out of order.
    """
    if text.count(BEGIN) != 1 or text.count(END) != 1 or text.index(BEGIN) > text.index(END):
        raise ValueError(f'the page must hold one {BEGIN} line followed by one {END} line')
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f'{head}{BEGIN}\n\n{generated.rstrip()}\n\n{END}{tail}'


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = p.add_mutually_exclusive_group()
    mode.add_argument('--write', action='store_true', help=f'rewrite the tables in {PAGE.name}')
    mode.add_argument('--check', action='store_true', help=f'exit 1 if {PAGE.name} differs from the code')
    args = p.parse_args(argv)
    generated = tables()
    if not (args.write or args.check):
        print(generated)
        return 0
    text = PAGE.read_text(encoding='utf-8')
    wanted = page_with_tables(text, generated)
    if args.write:
        if wanted != text:
            PAGE.write_text(wanted, encoding='utf-8')
        print(f'{PAGE}: {"rewritten" if wanted != text else "up to date"}')
        return 0
    if wanted != text:
        print(f'{PAGE} disagrees with the code; run: scripts/in-env python tools/param_table.py --write',
              file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
