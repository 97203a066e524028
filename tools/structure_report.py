"""The shape of the code: package dependencies, line shares, the largest file, the longest function, ``noqa``.

Reads the Python sources only (``ast``), so it runs without ROS:

* the package dependency graph, from the imports of each package under
  ``src/`` (every ``import deap_x`` or ``from deap_x ...`` at any depth), and
  the import graph of the modules inside each package; a circle in either is
  listed (Tarjan's strongly connected components);
* each package's share of the product lines (all ``.py`` lines under
  ``src/<package>/``, the ``setup.py`` included);
* the largest files and the longest functions (``def`` to its last line),
  of the product and of ``bench/``, ``tools/`` and ``tests/``, and whether a
  comment on the line above says why it is long (``# long:``);
* the count of ``noqa`` comments in all of them.

Usage:
    python tools/structure_report.py [--json FILE] [--check]

``--check`` exits 1 when a target is missed: a circle, a package above 30 %
of the product lines, a file above 600 lines or a function above 80 lines
without a ``# long:`` comment.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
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
            deps.update(n.split('.')[0] for n in imports if n.split('.')[0] in pkgs and n.split('.')[0] != name)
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', type=Path, help='also write the figures to this file')
    parser.add_argument('--check', action='store_true', help='exit 1 when a target is missed')
    args = parser.parse_args(argv)
    report = build()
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
