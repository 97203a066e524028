"""Every node's parameters as Markdown tables: the generated parts of docs/topics-and-parameters.md
and docs/safety.md (the HV driver's safety parameters with their live rules).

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
from deap_driver.hv_safety import AMPLIFIER_MODEL, FIXED_WHILE_ARMED, HV_SAFETY_PARAMS, LOWER_IS_SAFER
from deap_driver.load_cell_logic import LOAD_CELL_PARAMS
from deap_sim import plant_node

DOCS = Path(__file__).resolve().parents[1] / 'docs'
#: The page the node tables live in, and the markers around them.
PAGE = DOCS / 'topics-and-parameters.md'
BEGIN = '<!-- BEGIN tools/param_table.py -->'
END = '<!-- END tools/param_table.py -->'
#: The page of the safety parameters' table, and its markers.
SAFETY_PAGE = DOCS / 'safety.md'
SAFETY_BEGIN = '<!-- BEGIN tools/param_table.py safety -->'
SAFETY_END = '<!-- END tools/param_table.py safety -->'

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


def live_rule(spec) -> str:
    """When a parameter may change: the HV driver's safety rules (deap_driver.hv_safety)."""
    if spec.read_only:
        return 'no'
    if spec.name in LOWER_IS_SAFER:
        return 'lower: yes; higher: disarmed only'
    if spec.name in FIXED_WHILE_ARMED:
        return 'disarmed only'
    if spec.name in AMPLIFIER_MODEL:
        return 'yes, unless it raises the V_sig limit: then disarmed only'
    return 'yes'


def safety_table() -> str:
    """The HV driver's safety parameters: default, range, live rule, and why."""
    out = ['| parameter | default | unit | range | live (armed) | meaning and reason of the range |',
           '| --- | --- | --- | --- | --- | --- |']
    for spec in HV_SAFETY_PARAMS:
        description = spec.description.replace('|', '\\|')
        out.append(f'| `{spec.name}` | {_default(spec.default)} | {spec.unit} | {_range(spec)} | '
                   f'{live_rule(spec)} | {description} |')
    return '\n'.join(out) + '\n'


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
                       f'{_range(spec)} | {live_rule(spec)} | {description} |')
        out.append('')
    return '\n'.join(out)


def page_with_tables(text: str, generated: str, begin: str = BEGIN, end: str = END) -> str:
    """``text`` with what lies between ``begin`` and ``end`` replaced by ``generated``.

    Raises:
        ValueError: the markers are missing, repeated or out of order.
    """
    if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
        raise ValueError(f'the page must hold one {begin} line followed by one {end} line')
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f'{head}{begin}\n\n{generated.rstrip()}\n\n{end}{tail}'


def generated_pages() -> list[tuple[Path, str, str, str]]:
    """(page, generated text, begin marker, end marker) of every generated part."""
    return [(PAGE, tables(), BEGIN, END), (SAFETY_PAGE, safety_table(), SAFETY_BEGIN, SAFETY_END)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = p.add_mutually_exclusive_group()
    mode.add_argument('--write', action='store_true', help='rewrite the tables in the pages')
    mode.add_argument('--check', action='store_true', help='exit 1 if a page differs from the code')
    args = p.parse_args(argv)
    if not (args.write or args.check):
        for _page, generated, _begin, _end in generated_pages():
            print(generated)
        return 0
    status = 0
    for page, generated, begin, end in generated_pages():
        text = page.read_text(encoding='utf-8')
        wanted = page_with_tables(text, generated, begin, end)
        if args.write:
            if wanted != text:
                page.write_text(wanted, encoding='utf-8')
            print(f'{page}: {"rewritten" if wanted != text else "up to date"}')
        elif wanted != text:
            print(f'{page} disagrees with the code; run: scripts/in-env python tools/param_table.py '
                  '--write', file=sys.stderr)
            status = 1
    return status


if __name__ == '__main__':
    sys.exit(main())
