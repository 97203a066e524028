"""The shape of the code: package dependencies, line shares, the largest file, the longest function, ``noqa``.

Reads the Python sources only (``ast``), so it runs without ROS:

* the package dependency graph, from the imports of each package under
  ``src/`` (every ``import deap_x`` or ``from deap_x ...`` at any depth), and
  the import graph of the modules inside each package; a circle in either is
  listed (Tarjan's strongly connected components);
* the project's packages each ``package.xml`` declares (``depend``,
  ``build_depend``, ``exec_depend``), and every import of a package that its
  ``package.xml`` does not declare (colcon would build them in any order);
* each package's share of the product lines (all ``.py`` lines under
  ``src/<package>/``, the ``setup.py`` included);
* the largest files and the longest functions (``def`` to its last line),
  of the product and of ``bench/``, ``tools/`` and ``tests/``, and whether a
  comment on the line above says why it is long (``# long:``);
* the count of ``noqa`` comments in all of them.

Usage:
    python tools/structure_report.py [--json FILE] [--check] [--mermaid] [--png FILE] [--write-docs]

``--mermaid`` prints the package graph as a Mermaid ``graph`` block (the one
in docs/architecture.md); ``--png FILE`` draws it with matplotlib
(docs/img/packages.png); ``--write-docs`` rewrites both, the block between
the page's markers (``tests/test_docs.py`` checks it). An arrow points from a package to one it imports; a
dotted arrow is a dependency its ``package.xml`` declares and its Python code
does not import (``deap_msgs``'s interfaces are imported as ``deap_msgs.msg``).

``--check`` exits 1 when a target is missed: a circle, an import that the
package's ``package.xml`` does not declare, a package above 30 % of the
product lines, a file above 600 lines or a function above 80 lines without a
``# long:`` comment.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
import xml.etree.ElementTree as ElementTree
from dataclasses import asdict, dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
#: Folders of code that is not a package but is read and counted.
OTHER_DIRS = ('bench', 'tools', 'tests')
MAX_PACKAGE_SHARE = 0.30
MAX_FILE_LINES = 600
MAX_FUNCTION_LINES = 80
#: A comment on the line above a ``def``, or in a module's first lines, that says why it is long.
LONG_MARK = '# long:'
#: The page that shows the package graph, the markers around its Mermaid block, and its picture.
ARCHITECTURE_PAGE = REPO / 'docs' / 'architecture.md'
MERMAID_BEGIN = '<!-- BEGIN tools/structure_report.py --mermaid -->'
MERMAID_END = '<!-- END tools/structure_report.py --mermaid -->'
PACKAGE_PICTURE = REPO / 'docs' / 'img' / 'packages.png'
#: The package picture's spacing: between rows, and between the boxes of a row.
ROW_GAP = 1.6
BOX_GAP = 3.0


@dataclass
class Function:
    path: str
    name: str
    lines: int
    explained: bool


@dataclass
class Report:
    package_lines: dict[str, int] = field(default_factory=dict)
    package_deps: dict[str, list[str]] = field(default_factory=dict)
    manifest_deps: dict[str, list[str]] = field(default_factory=dict)
    package_cycles: list[list[str]] = field(default_factory=list)
    module_cycles: list[list[str]] = field(default_factory=list)
    largest_files: list[tuple[str, int, bool]] = field(default_factory=list)
    longest_functions: list[Function] = field(default_factory=list)
    noqa: int = 0
    noqa_sites: list[str] = field(default_factory=list)

    @property
    def total_lines(self) -> int:
        return sum(self.package_lines.values())

    def share(self, package: str) -> float:
        return self.package_lines[package] / self.total_lines if self.total_lines else 0.0


def packages() -> dict[str, Path]:
    """``{name: folder of its Python package}`` for every package under ``src/`` that has Python code."""
    found = {}
    for pkg in sorted((REPO / 'src').iterdir()):
        if (pkg / pkg.name / '__init__.py').is_file():
            found[pkg.name] = pkg
    return found


def manifests() -> dict[str, list[str]]:
    """``{name: the project's packages its package.xml declares}`` for every package under ``src/``.

    ``depend``, ``build_depend`` and ``exec_depend``; a ``test_depend`` is no dependency of the product.
    """
    paths = sorted((REPO / 'src').glob('*/package.xml'))
    names = {path.parent.name for path in paths}
    found = {}
    for path in paths:
        root = ElementTree.parse(path).getroot()
        declared = {(element.text or '').strip() for tag in ('depend', 'build_depend', 'exec_depend')
                    for element in root.iter(tag)}
        found[path.parent.name] = sorted(declared & names - {path.parent.name})
    return found


def imported_names(tree: ast.AST, module: str) -> set[str]:
    """Absolute dotted names a module imports (relative imports resolved against ``module``)."""
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split('.')[:-node.level] if node.level else []
                prefix = '.'.join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ''
            names.add(prefix)
            names.update(f'{prefix}.{alias.name}' for alias in node.names)
    return names


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node, or with a self-edge (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(node: str) -> None:
        index[node] = low[node] = counter[0]
        counter[0] += 1
        stack.append(node)
        on_stack.add(node)
        for nxt in graph.get(node, ()):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1 or node in graph.get(node, ()):
                found.append(sorted(component))

    sys.setrecursionlimit(10000)
    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts = parts[:-1]
    return '.'.join(parts)


def functions(tree: ast.AST, path: str, source_lines: list[str]) -> list[Function]:
    found = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            first = min([node.lineno] + [d.lineno for d in node.decorator_list])
            above = source_lines[first - 2].strip() if first >= 2 else ''
            found.append(Function(path, node.name, node.end_lineno - node.lineno + 1, above.startswith(LONG_MARK)))
    return found


def build() -> Report:
    report = Report()
    pkgs = packages()
    report.manifest_deps = manifests()
    # a package without Python code (deap_msgs) is still imported: deap_msgs.msg
    known = set(pkgs) | set(report.manifest_deps)
    module_graph: dict[str, set[str]] = {}
    files: list[tuple[str, int, bool]] = []
    funcs: list[Function] = []

    def read(path: Path) -> tuple[str, ast.AST | None]:
        text = path.read_text(encoding='utf-8')
        try:
            return text, ast.parse(text)
        except SyntaxError:
            return text, None

    def count(path: Path, text: str, tree: ast.AST | None) -> None:
        rel = str(path.relative_to(REPO))
        lines = text.splitlines()
        head = '\n'.join(lines[:40])
        files.append((rel, len(lines), LONG_MARK in head))
        for number, line in enumerate(lines, 1):
            if 'noqa' in line and '#' in line and 'noqa' in line[line.index('#'):]:
                report.noqa += 1
                report.noqa_sites.append(f'{rel}:{number}')
        if tree is not None:
            funcs.extend(functions(tree, rel, lines))

    for name, folder in pkgs.items():
        deps: set[str] = set()
        total = 0
        for path in sorted(folder.rglob('*.py')):
            if 'test' in path.relative_to(folder).parts[:1]:
                continue
            text, tree = read(path)
            total += len(text.splitlines())
            count(path, text, tree)
            if tree is None or path.name == 'setup.py':
                continue
            module = module_name(path, folder)
            imports = imported_names(tree, module)
            deps.update(n.split('.')[0] for n in imports if n.split('.')[0] in known and n.split('.')[0] != name)
            module_graph[module] = {n for n in imports}
        report.package_lines[name] = total
        report.package_deps[name] = sorted(deps)
    for other in OTHER_DIRS:
        for path in sorted((REPO / other).rglob('*.py')):
            text, tree = read(path)
            count(path, text, tree)

    modules = set(module_graph)
    resolved: dict[str, set[str]] = {}
    for module, imports in module_graph.items():
        targets = set()
        for name in imports:
            # an imported name is a module, or a name inside one: take the longest module prefix
            parts = name.split('.')
            for cut in range(len(parts), 0, -1):
                candidate = '.'.join(parts[:cut])
                if candidate in modules:
                    if candidate != module:
                        targets.add(candidate)
                    break
        # a package's __init__ importing its own submodules is not a circle of design
        resolved[module] = {t for t in targets if not t.startswith(module + '.')}
    report.module_cycles = cycles(resolved)
    report.package_cycles = cycles({k: set(v) for k, v in report.package_deps.items()})
    ranked_files = sorted(files, key=lambda f: -f[1])
    report.largest_files = [f for i, f in enumerate(ranked_files) if i < 10 or f[1] > MAX_FILE_LINES]
    ranked = sorted(funcs, key=lambda f: -f.lines)
    report.longest_functions = [f for i, f in enumerate(ranked) if i < 15 or f.lines > MAX_FUNCTION_LINES]
    return report


def misses(report: Report) -> list[str]:
    found = [f'package circle: {" -> ".join(c)}' for c in report.package_cycles]
    found += [f'module circle: {" -> ".join(c)}' for c in report.module_cycles]
    found += [f'{name} imports {dep}, which its package.xml does not declare'
              for name, deps in report.package_deps.items() for dep in deps
              if name in report.manifest_deps and dep not in report.manifest_deps[name]]
    found += [f'{name} holds {report.share(name):.0%} of the product lines (max {MAX_PACKAGE_SHARE:.0%})'
              for name in report.package_lines if report.share(name) > MAX_PACKAGE_SHARE]
    found += [f'{path}: {lines} lines (max {MAX_FILE_LINES})'
              for path, lines, why in report.largest_files if lines > MAX_FILE_LINES and not why]
    found += [f'{f.path} {f.name}(): {f.lines} lines (max {MAX_FUNCTION_LINES})'
              for f in report.longest_functions if f.lines > MAX_FUNCTION_LINES and not f.explained]
    return found


def print_report(report: Report) -> None:
    print(f'product lines (src/): {report.total_lines}')
    print('| package | lines | share | depends on |')
    print('| --- | --- | --- | --- |')
    for name, lines in sorted(report.package_lines.items(), key=lambda kv: -kv[1]):
        print(f'| {name} | {lines} | {report.share(name):.1%} | {", ".join(report.package_deps[name]) or "-"} |')
    print(f'package circles: {report.package_cycles or "none"}')
    print(f'module circles: {report.module_cycles or "none"}')
    print('largest files:')
    for path, lines, why in report.largest_files[:5]:
        print(f'  {lines:5d}  {path}{"  (says why)" if why else ""}')
    print('longest functions:')
    for f in report.longest_functions[:5]:
        print(f'  {f.lines:5d}  {f.path} {f.name}(){"  (says why)" if f.explained else ""}')
    print(f'noqa comments: {report.noqa}')


def edges(report: Report) -> list[tuple[str, str, bool]]:
    """(package, a package it depends on, whether its Python code imports it), sorted."""
    out = set()
    for name in set(report.package_deps) | set(report.manifest_deps):
        imported = set(report.package_deps.get(name, ()))
        for dep in imported | set(report.manifest_deps.get(name, ())):
            out.add((name, dep, dep in imported))
    return sorted(out)


def layers(report: Report) -> dict[str, int]:
    """Each package's layer: 0 for one that depends on no package of the project, else one above its
    highest dependency."""
    deps: dict[str, set[str]] = {}
    for name, dep, _ in edges(report):
        deps.setdefault(name, set()).add(dep)
        deps.setdefault(dep, set())
    for name in report.manifest_deps:
        deps.setdefault(name, set())
    level: dict[str, int] = {}

    def of(name: str, seen: frozenset = frozenset()) -> int:
        if name not in level:
            below = [of(d, seen | {name}) for d in deps[name] if d not in seen]
            level[name] = 1 + max(below) if below else 0
        return level[name]

    for name in sorted(deps):
        of(name)
    return level


def mermaid(report: Report) -> str:
    """The package graph as a Mermaid block: ``A --> B`` where A imports B, ``A -.-> B`` where it only declares it."""
    out = ['```mermaid', 'graph TD']
    for name, dep, imported in edges(report):
        out.append(f'    {name} {"-->" if imported else "-.->"} {dep}')
    out.append('```')
    return '\n'.join(out) + '\n'


def page_with_graph(text: str, report: Report) -> str:
    """``text`` (docs/architecture.md) with the Mermaid block between the markers made ``report``'s.

    Raises:
        ValueError: the markers are missing, repeated or out of order.
    """
    if (text.count(MERMAID_BEGIN) != 1 or text.count(MERMAID_END) != 1
            or text.index(MERMAID_BEGIN) > text.index(MERMAID_END)):
        raise ValueError(f'the page must hold one {MERMAID_BEGIN} line followed by one {MERMAID_END} line')
    head, rest = text.split(MERMAID_BEGIN, 1)
    _, tail = rest.split(MERMAID_END, 1)
    return f'{head}{MERMAID_BEGIN}\n{mermaid(report)}{MERMAID_END}{tail}'


def _layout(rows: dict[int, list[str]], all_edges: list[tuple[str, str, bool]]) -> dict[str, tuple[float, float]]:
    """Positions of the boxes: the order in each row and the shift of each row that let the fewest edges cross a box.

    Rows are ``ROW_GAP`` apart; the packages of a row are ``BOX_GAP`` apart, the row shifted by
    whole half gaps. Every arrangement is tried (the graph is small) and scored by the edges
    that pass through a box not their own, then by the sum of the edges' lengths.
    """
    import itertools

    def half_width(name: str) -> float:
        return 0.09 * len(name) + 0.3

    levels = sorted(rows)
    orders = [list(itertools.permutations(rows[lvl])) for lvl in levels]
    shifts = [(0.0,) if i == 0 else (-1.5, -0.75, 0.0, 0.75, 1.5) for i in range(len(levels))]
    best, best_score = None, None
    choices = [list(itertools.product(o, sh)) for o, sh in zip(orders, shifts)]
    total = 1
    for c in choices:
        total *= len(c)
    if total > 200000:  # too many to try: rows as they are, unshifted
        choices = [[(tuple(rows[lvl]), 0.0)] for lvl in levels]
    for pick in itertools.product(*choices):
        where = {}
        for lvl, (order, shift) in zip(levels, pick):
            for i, name in enumerate(order):
                where[name] = ((i - (len(order) - 1) / 2) * BOX_GAP + shift, lvl * ROW_GAP)
        hits, length = 0, 0.0
        for name, dep, _ in all_edges:
            (x0, y0), (x1, y1) = where[name], where[dep]
            length += ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5
            for other, (x, y) in where.items():
                if other in (name, dep) or not (min(y0, y1) < y < max(y0, y1)):
                    continue
                cross = x0 + (x1 - x0) * (y - y0) / (y1 - y0)
                if abs(cross - x) < half_width(other):
                    hits += 1
        score = (hits, length)
        if best_score is None or score < best_score:
            best, best_score = where, score
    return best


def draw(report: Report, path: Path) -> None:
    """The package graph as a PNG: one row per layer, the packages that depend on nothing at the bottom.

    An edge that another path already implies (A -> B -> C makes A -> C implied) is drawn thin
    and light, so that the graph's backbone stands out; every edge is drawn.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    level = layers(report)
    all_edges = edges(report)
    deps: dict[str, set[str]] = {}
    for name, dep, _ in all_edges:
        deps.setdefault(name, set()).add(dep)

    def reaches(start: str, goal: str, skip: tuple[str, str]) -> bool:
        todo, seen = [start], set()
        while todo:
            node = todo.pop()
            for nxt in deps.get(node, ()):
                if (node, nxt) == skip or nxt in seen:
                    continue
                if nxt == goal:
                    return True
                seen.add(nxt)
                todo.append(nxt)
        return False

    rows: dict[int, list[str]] = {}
    for name in sorted(level):
        rows.setdefault(level[name], []).append(name)
    where = _layout(rows, all_edges)
    xs = [x for x, _ in where.values()]
    fig, ax = plt.subplots(figsize=(max(xs) - min(xs) + 4, 1.25 * len(rows) + 1.2))
    for name, dep, imported in all_edges:
        (x0, y0), (x1, y1) = where[name], where[dep]
        implied = reaches(name, dep, (name, dep))
        ax.annotate('', xy=(x1, y1 + 0.28), xytext=(x0, y0 - 0.28),
                    arrowprops=dict(arrowstyle='-|>', color='0.82' if implied else '0.25',
                                    linestyle='-' if imported else ':', lw=0.8 if implied else 1.6,
                                    shrinkA=1, shrinkB=1), zorder=1 if implied else 2)
    for name, (x, y) in where.items():
        ax.text(x, y, name, ha='center', va='center', fontsize=11, family='monospace', zorder=3,
                bbox=dict(boxstyle='round,pad=0.5', fc='#e8f0fb', ec='#4a6fa5'))
    ax.set_xlim(min(xs) - 1.8, max(xs) + 1.8)
    ax.set_ylim(-0.6, (len(rows) - 1) * 1.6 + 0.6)
    ax.axis('off')
    ax.set_title('deap-bench packages: an arrow points to a package it depends on\n'
                 '(dotted: declared in package.xml, not imported; light: also implied through another)',
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', type=Path, help='also write the figures to this file')
    parser.add_argument('--check', action='store_true', help='exit 1 when a target is missed')
    parser.add_argument('--mermaid', action='store_true', help='print only the package graph as a Mermaid block')
    parser.add_argument('--png', type=Path, help='also draw the package graph to this PNG file')
    parser.add_argument('--write-docs', action='store_true',
                        help='rewrite the package graph of docs/architecture.md and docs/img/packages.png')
    args = parser.parse_args(argv)
    report = build()
    if args.png:
        draw(report, args.png)
    if args.write_docs:
        text = ARCHITECTURE_PAGE.read_text(encoding='utf-8')
        ARCHITECTURE_PAGE.write_text(page_with_graph(text, report), encoding='utf-8')
        draw(report, PACKAGE_PICTURE)
    if args.mermaid:
        print(mermaid(report), end='')
        return 0
    print_report(report)
    if args.json:
        data = asdict(report)
        data['total_lines'] = report.total_lines
        args.json.write_text(json.dumps(data, indent=1) + '\n', encoding='utf-8')
    missed = misses(report)
    for line in missed:
        print(f'missed: {line}')
    return 1 if (args.check and missed) else 0


if __name__ == '__main__':
    sys.exit(main())
