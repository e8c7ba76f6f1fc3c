"""The package's layout rules (docs/architecture.md): the import layers, no import circle, no
private name used across a module line, the master free of the formation's names, module and
function sizes. Read from the sources with :mod:`ast`; nothing is imported or run.

Layers, bottom up: base (``defaults``, ``errors``, ``file_versions``, ``garbage``, ``interrupts``, ``output``, ``paths``,
``progress``: importable from anywhere) < ``laws/`` < ``fmu/`` < ``ssp/`` < ``master/`` <
``engines/`` < ``formation/`` < ``views/`` < the commands (the package root's other modules:
``build``, ``run``, ``run_plan``, ``compare``, ``container``, ``crosscheck``, ``cli``,
``__main__``; and ``sweep/``, ``analysis/``). A module may import its own layer and the layers
below it, never one above; no module reaches itself through imports.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "quadfmi"
BASE = {"quadfmi", "quadfmi.defaults", "quadfmi.errors", "quadfmi.file_versions", "quadfmi.garbage", "quadfmi.interrupts", "quadfmi.output", "quadfmi.paths",
        "quadfmi.progress"}
#: bottom up, above the base; the rest is the commands
LAYERS = ("laws", "fmu", "ssp", "master", "engines", "formation", "views")
#: what only the formation's layer may know: the names of a quad's components in the signal table
FORMATION_NAMES = ("_plant", "_supervisor", "_reference", "_controller")
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 60


def layer(module: str) -> int:
    """0 for the base, 1.. for the layers, one more for the commands."""
    if module in BASE:
        return 0
    parts = module.split(".")
    if len(parts) > 1 and parts[1] in LAYERS:
        return 1 + LAYERS.index(parts[1])
    return 1 + len(LAYERS)


def module_name(path: Path, root: Path = PACKAGE) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(tree: ast.AST, module: str, known: set[str]) -> set[str]:
    """The package's modules that ``module`` imports anywhere (top level or inside functions)."""
    is_package = any(k.startswith(module + ".") for k in known)
    package = module if is_package else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            names = [f"{base}.{alias.name}" for alias in node.names]
        else:
            continue
        for name in names:
            while name and name not in known:       # `from pkg import name`: the module, else pkg
                name = name.rpartition(".")[0]
            if name and name != module:
                found.add(name)
    return found


def private_uses(tree: ast.AST, module: str, known: set[str]) -> list[str]:
    """Where ``module`` uses another module's private name (one leading underscore):
    ``from X import _y`` or ``X._y`` (``X`` a module of the package, imported under any name)."""
    is_package = any(k.startswith(module + ".") for k in known)
    package = module if is_package else module.rpartition(".")[0]
    found, bound = [], {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__") and base != module:
                    found.append(f"{module}: from {base} import {alias.name}")
                if f"{base}.{alias.name}" in known:
                    bound[alias.asname or alias.name] = f"{base}.{alias.name}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in known:
                    bound[alias.asname or alias.name.partition(".")[0]] = alias.asname and alias.name
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            chain, value = [], node.value
            while isinstance(value, ast.Attribute):
                chain.append(value.attr)
                value = value.value
            if isinstance(value, ast.Name) and value.id in bound:
                owner = ".".join([bound[value.id] or value.id, *reversed(chain)])
                if owner in known and owner != module:
                    found.append(f"{module}: {owner}.{node.attr}")
    return found


def string_constants(tree: ast.AST) -> list[str]:
    """The string constants of a module's code (its docstrings left out)."""
    docstrings = {id(node.body[0].value) for node in ast.walk(tree)
                  if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
                  and node.body and isinstance(node.body[0], ast.Expr)}
    return [node.value for node in ast.walk(tree) if isinstance(node, ast.Constant)
            and isinstance(node.value, str) and id(node) not in docstrings]


def import_graph(sources: dict[str, str]) -> dict[str, set[str]]:
    """module -> the modules it imports, for sources given as {module name: text}."""
    known = set(sources)
    return {m: imports(ast.parse(text), m, known) for m, text in sources.items()}


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    return sorted(f"{a} -> {b}" for a, targets in graph.items() for b in targets if layer(b) > layer(a))


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected set of two or more modules (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _docstring_lines(tree: ast.AST) -> set[int]:
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                    and isinstance(first.value.value, str):
                lines.update(range(first.lineno, first.end_lineno + 1))
    return lines


def _exempt(function: ast.AST, module: str) -> bool:
    """The laws' straight-line equations (no branch or loop statement) and argparse declarations
    (mostly ``add_argument`` / ``add_parser`` calls)."""
    statements = [n for n in ast.walk(function) if isinstance(n, ast.stmt) and n is not function]
    if module.startswith("quadfmi.laws") and not any(isinstance(n, (ast.If, ast.For, ast.While))
                                                     for n in statements):
        return True
    calls = [n for n in ast.walk(function) if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)]
    declaring = [c for c in calls if c.func.attr in ("add_argument", "add_parser", "add_subparsers",
                                                     "set_defaults", "add_mutually_exclusive_group")]
    return len(declaring) >= 0.5 * len(statements)


def long_functions(text: str, module: str) -> list[str]:
    """``name: N code lines`` for each function over the limit (code lines: not blank, not a
    comment, not a docstring)."""
    tree = ast.parse(text)
    lines, docs = text.splitlines(), _docstring_lines(tree)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not _exempt(node, module):
            n = sum(1 for i in range(node.lineno, node.end_lineno + 1)
                    if i not in docs and lines[i - 1].strip() and not lines[i - 1].strip().startswith("#"))
            if n > MAX_FUNCTION_LINES:
                found.append(f"{module}.{node.name}: {n} code lines")
    return found


@pytest.fixture(scope="module")
def sources() -> dict[str, str]:
    return {module_name(p): p.read_text() for p in sorted(PACKAGE.rglob("*.py"))
            if "pythonfmu" not in p.parts}        # the FMUs' scripts import their bundled copies


def test_no_import_runs_up_the_layers(sources):
    graph = import_graph(sources)
    assert upward_imports(graph) == []
    # the check sees the layers: the master imports the SSP reader, the engines the master, the
    # formation the master's accumulator, the views the formation, the commands the views
    assert "quadfmi.ssp.reader" in graph["quadfmi.master.plan"]
    assert "quadfmi.master.records" in graph["quadfmi.engines.common"]
    assert "quadfmi.master.accumulator" in graph["quadfmi.formation.summary"]
    assert "quadfmi.formation.summary" in graph["quadfmi.views.plots"]
    assert {"quadfmi.engines.recording", "quadfmi.views.flight"} <= graph["quadfmi.run"]
    assert layer("quadfmi.master.records") < layer("quadfmi.engines.common") < layer("quadfmi.formation.summary") \
        < layer("quadfmi.views.plots") < layer("quadfmi.run")


def test_no_private_name_crosses_a_module_line(sources):
    known = set(sources)
    assert [use for m, text in sources.items() for use in private_uses(ast.parse(text), m, known)] == []


def test_the_master_names_no_component_of_a_formation(sources):
    """The master steps any SSP: no string of its code names a quad's component."""
    named = [f"{m}: {text!r}" for m, source in sources.items() if m.startswith("quadfmi.master")
             for text in string_constants(ast.parse(source)) if any(n in text for n in FORMATION_NAMES)]
    assert named == []


def test_no_import_circle(sources):
    assert circles(import_graph(sources)) == []


def test_module_and_function_sizes(sources):
    big = [f"{m}: {text.count(chr(10))} lines" for m, text in sources.items()
           if text.count("\n") > MAX_MODULE_LINES]
    assert big == []
    assert [f for m, text in sources.items() for f in long_functions(text, m)] == []


def test_the_checks_catch_what_they_forbid():
    fake = {"quadfmi.laws.a": "from quadfmi.master import simulate\n",
            "quadfmi.master": "import quadfmi.master.b\n",
            "quadfmi.master.b": "def f():\n    from quadfmi.fmu import c\n",
            "quadfmi.fmu": "", "quadfmi.fmu.c": "from quadfmi.master.b import f\n",
            "quadfmi.run": "from quadfmi.master import simulate\nfrom quadfmi.errors import UserError\n",
            "quadfmi.errors": ""}
    graph = import_graph(fake)
    assert upward_imports(graph) == ["quadfmi.fmu.c -> quadfmi.master.b", "quadfmi.laws.a -> quadfmi.master"]
    assert circles(graph) == [["quadfmi.fmu.c", "quadfmi.master.b"]]
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    branchy = "def f(x):\n    '''doc'''\n    # comment\n\n    if x:\n        pass\n" + body
    assert long_functions(branchy, "quadfmi.master.m") == [f"quadfmi.master.m.f: {MAX_FUNCTION_LINES + 3} code lines"]
    assert long_functions(branchy.replace("    if x:\n        pass\n", "    pass\n"), "quadfmi.master.m") != []
    # straight-line laws are exempt, branching ones are not
    assert long_functions(branchy.replace("    if x:\n        pass\n", ""), "quadfmi.laws.m") == []
    assert long_functions(branchy, "quadfmi.laws.m") != []
    # a view importing a command runs up; the formation importing the master does not
    assert upward_imports(import_graph({"quadfmi.views.a": "from quadfmi.run import x\n", "quadfmi.run": "",
                                        "quadfmi.formation.b": "import quadfmi.master\n", "quadfmi.master": ""})) \
        == ["quadfmi.views.a -> quadfmi.run"]


def test_the_private_check_catches_each_form():
    fake = {"quadfmi.a": "_hidden = 1\n__version__ = 2\ndef f():\n    return _hidden\n",
            "quadfmi.b": "from quadfmi.a import _hidden, __version__\n",
            "quadfmi.c": "import quadfmi.a\nx = quadfmi.a._hidden\n",
            "quadfmi.d": "from quadfmi import a\ndef g(self):\n    return a._hidden, self._own\n",
            "quadfmi.e.f": "from ..a import _hidden\n", "quadfmi.e": "",
            "quadfmi.g": "import quadfmi.a as alias\nalias._hidden\n", "quadfmi": ""}
    known = set(fake)
    found = sorted(use for m, text in fake.items() for use in private_uses(ast.parse(text), m, known))
    assert found == ["quadfmi.b: from quadfmi.a import _hidden", "quadfmi.c: quadfmi.a._hidden",
                     "quadfmi.d: quadfmi.a._hidden", "quadfmi.e.f: from quadfmi.a import _hidden",
                     "quadfmi.g: quadfmi.a._hidden"]
    assert string_constants(ast.parse('"""doc"""\nx = "leader_plant.x"\n')) == ["leader_plant.x"]
