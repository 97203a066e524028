"""The README and docs/ agree with the code and with themselves.

* the parameter tables of docs/topics-and-parameters.md are what
  tools/param_table.py generates from the nodes' ``ParamSpec`` tables, and its topic
  table names every topic of the bench and of the simulator's wires with its type;
* the package graph of docs/architecture.md is what tools/structure_report.py reads
  from the imports and the ``package.xml`` files;
* the README stays a page a newcomer reads (at most 10 KB), and links every page of docs/;
* every page of docs/results/ is linked from a page of docs/;
* every relative link of the README, CHANGELOG.md and docs/ reaches a file.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / 'README.md'
DOCS = REPO / 'docs'
PAGES = sorted(DOCS.glob('*.md'))
RESULTS = sorted((DOCS / 'results').glob('*.md'))
CHANGELOG = REPO / 'CHANGELOG.md'
LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)(?:\s+"[^"]*")?\)')


def _load_tool(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / 'tools' / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def _param_table():
    spec = importlib.util.spec_from_file_location('param_table', REPO / 'tools' / 'param_table.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_parameter_page_is_what_the_code_declares():
    tool = _param_table()
    text = tool.PAGE.read_text(encoding='utf-8')
    assert text == tool.page_with_tables(text, tool.tables()), (
        'docs/topics-and-parameters.md disagrees with the code: scripts/in-env python tools/param_table.py --write')
    # every declared parameter of every node has its row
    for specs in tool.NODES.values():
        for spec in specs:
            assert f'| `{spec.name}` |' in text, spec.name


def test_every_generated_page_part_is_what_the_code_declares():
    tool = _param_table()
    for page, generated, begin, end in tool.generated_pages():
        text = page.read_text(encoding='utf-8')
        assert text == tool.page_with_tables(text, generated, begin, end), (
            f'{page.name} disagrees with the code: scripts/in-env python tools/param_table.py --write')


def test_the_safety_page_gives_every_safety_parameter_its_live_rule():
    from deap_driver.hv_safety import HV_SAFETY_PARAMS

    tool = _param_table()
    text = tool.SAFETY_PAGE.read_text(encoding='utf-8')
    for spec in HV_SAFETY_PARAMS:
        row = next(line for line in text.splitlines() if line.startswith(f'| `{spec.name}` |'))
        assert tool.live_rule(spec) in row and 'disarmed' in row, spec.name


def test_the_topic_table_names_every_topic_with_its_type():
    from deap_bag.schemas import BENCH_TOPICS
    from deap_common import wires

    text = (DOCS / 'topics-and-parameters.md').read_text(encoding='utf-8')
    table = text[text.index('## Topics'):text.index('## Parameters')]
    rows = {}
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip('|').split('|')]
        if len(cells) >= 2 and cells[0].startswith('`'):
            for name in re.findall(r'`(/[^`]+)`', cells[0]):
                rows[name] = cells[1]
    expected = {spec.topic: spec.msgtype for role, spec in BENCH_TOPICS.items() if role != 'parameter_events'}
    # the wires are relative names: the table gives them in the root namespace
    expected.update({'/' + topic: 'std_msgs/msg/Float64' for topic in (
        wires.AMPLIFIER_INPUT, wires.AMPLIFIER_ENABLE, wires.HV_MONITOR, wires.CURRENT_MONITOR)})
    expected['/' + wires.LOAD_CELL_BRIDGE] = 'deap_msgs/msg/WireSample'
    for topic, msgtype in expected.items():
        assert topic in rows, f'docs/topics-and-parameters.md does not list {topic}'
        assert rows[topic] == msgtype.replace('/msg/', '/'), (topic, rows[topic], msgtype)


def test_the_package_graph_is_what_the_code_imports_and_declares():
    tool = _load_tool('structure_report')
    text = tool.ARCHITECTURE_PAGE.read_text(encoding='utf-8')
    assert text == tool.page_with_graph(text, tool.build()), (
        'docs/architecture.md disagrees with the packages: scripts/in-env python tools/structure_report.py '
        '--write-docs')
    assert tool.PACKAGE_PICTURE.is_file()


def test_the_generator_refuses_a_page_without_its_markers():
    tool = _param_table()
    with pytest.raises(ValueError, match='BEGIN'):
        tool.page_with_tables('# a page\n', tool.tables())
    with pytest.raises(ValueError):
        tool.page_with_tables(f'{tool.END}\n{tool.BEGIN}\n', tool.tables())


def test_the_readme_is_short_and_links_every_page():
    text = README.read_text(encoding='utf-8')
    assert len(text.encode('utf-8')) <= 10 * 1024
    assert 'bash scripts/demo.sh' in text and 'bash scripts/test.sh' in text
    assert PAGES, 'docs/ has no page'
    for page in PAGES:
        assert f'](docs/{page.name})' in text, f'the README does not link docs/{page.name}'


def test_every_results_page_is_linked_from_the_docs():
    linked = '\n'.join(page.read_text(encoding='utf-8') for page in PAGES)
    for page in RESULTS:
        assert f'](results/{page.name}' in linked, f'no page of docs/ links docs/results/{page.name}'


@pytest.mark.parametrize('page', [README, CHANGELOG, *PAGES, *RESULTS],
                         ids=lambda p: p.relative_to(REPO).as_posix())
def test_every_relative_link_reaches_a_file(page):
    text = page.read_text(encoding='utf-8')
    text = re.sub(r'```.*?```', '', text, flags=re.S)  # links in code blocks are not links
    lines = [line for line in text.splitlines() if line.startswith('#')]
    assert lines and lines[0].startswith('# '), 'a page starts with its title'
    for target in LINK.findall(text):
        if re.match(r'[a-z]+:', target) or target.startswith('#'):
            continue
        path = (page.parent / target.split('#', 1)[0]).resolve()
        assert path.exists(), f'{page.name}: {target} does not exist'
