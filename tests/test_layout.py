"""The layout of the package (docs/design.md, "Layout"): data flows one way,
no import cycle, small modules, and only the top layer touches files,
matplotlib or the terminal."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "trajrisk"
ROOT = SRC.parents[1]

# Layers, lowest first: a module may import only from its own layer or below.
LAYERS = [
    ("utilities", ["_validate", "_linalg", "_exact"]),
    ("model", ["plans", "systems", "lqg", "models", "intra_step"]),
    ("closed-loop distribution", ["distribution", "closed_loop"]),
    ("event probabilities", ["geometry", "_ck", "_ck3", "gaussian", "screening", "pair_summary", "events", "triples", "continuous"]),
    ("bounds and estimators", ["bounds", "estimators", "continuous_bounds"]),
    ("reports", ["report"]),
    ("top", ["planning", "experiments", "parallel", "scenario", "_scenario_fields", "plotting", "cli", "__init__", "__main__"]),
]
LAYER = {name: i for i, (_, names) in enumerate(LAYERS) for name in names}
IO_MODULES = {"plotting", "scenario", "cli"}  # (and _scenario_fields, which reads no file)


def modules():
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).with_suffix("")
        yield ".".join(rel.parts), path


def top(dotted: str) -> str:
    return dotted.split(".")[0]


def imports(name: str, path: Path) -> set[str]:
    """Package-internal modules imported by a module (dotted, relative to trajrisk)."""
    tree = ast.parse(path.read_text())
    pkg = name.split(".")[:-1] if path.name != "__init__.py" else name.split(".")[:-1]
    if path.name == "__init__.py":
        pkg = name.split(".")[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = (name.split(".")[: -1] if path.name != "__init__.py" else name.split(".")[:-1])
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                mod = ".".join([*base, *(node.module.split(".") if node.module else [])])
            elif node.module and node.module.startswith("trajrisk"):
                mod = node.module[len("trajrisk"):].lstrip(".")
            else:
                continue
            if mod:
                out.add(mod)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("trajrisk."):
                    out.add(a.name[len("trajrisk."):])
    del pkg
    return out


def test_every_module_has_a_layer():
    for name, _ in modules():
        assert top(name) in LAYER, f"{name}: add it to a layer in tests/test_layout.py and docs/design.md"


def test_imports_flow_one_way():
    for name, path in modules():
        mine = LAYER[top(name)]
        for dep in imports(name, path):
            if top(dep) == top(name) or top(dep) == "":
                continue
            assert LAYER[top(dep)] <= mine, f"{name} imports {dep}, a layer above it"


def test_no_import_cycle():
    graph = {name: {d for d in imports(name, path)} for name, path in modules()}
    names = set(graph)

    def resolve(d):  # a package import means its __init__
        return d if d in names else (f"{d}.__init__" if f"{d}.__init__" in names else None)

    graph = {n: {r for d in ds if (r := resolve(d)) and r != n} for n, ds in graph.items()}
    # a package's __init__ importing its own submodules is its job, not a cycle
    state: dict[str, int] = {}

    def visit(n, stack):
        state[n] = 1
        for m in graph[n]:
            if n.endswith("__init__") and m.startswith(n[: -len("__init__")]):
                continue
            if state.get(m) == 1:
                cyc = stack[stack.index(m):] + [m] if m in stack else [n, m]
                pytest.fail(f"import cycle: {' -> '.join(cyc)}")
            if state.get(m) is None:
                visit(m, stack + [m])
        state[n] = 2

    for n in graph:
        if state.get(n) is None:
            visit(n, [n])


def test_modules_are_small():
    compiled = [(str(p.relative_to(SRC)), p) for p in sorted(SRC.rglob("*.pyx"))]
    assert compiled, "the compiled kernels' sources are part of the layout"
    for name, path in [*modules(), *compiled]:
        lines = len(path.read_text().splitlines())
        assert lines <= 600, f"{name}: {lines} lines (at most 600: one idea per module)"


def _io_uses(tree):
    """(line, what) for each use of files, the terminal or matplotlib in a module."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name) and f.id in ("open", "print", "input"):
                yield node.lineno, f.id
            if isinstance(f, ast.Attribute) and f.attr in ("read_text", "write_text", "read_bytes", "write_bytes", "mkdir"):
                yield node.lineno, f.attr
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "sys" and node.attr in ("stdout", "stderr", "stdin"):
            yield node.lineno, f"sys.{node.attr}"
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            if any(n.split(".")[0] == "matplotlib" for n in names):
                yield node.lineno, "matplotlib"


def test_only_the_top_layer_touches_files_and_the_terminal():
    for name, path in modules():
        if top(name) in IO_MODULES or top(name) in ("experiments", "__main__"):
            continue
        for line, what in _io_uses(ast.parse(path.read_text())):
            # the planner's subprocess pipe carries pickles, not user files
            if name == "planning.rrt_star" and what.startswith("sys."):
                continue
            pytest.fail(f"{name}:{line}: {what} (only {', '.join(sorted(IO_MODULES))} touch files, the terminal or matplotlib)")


def test_no_citation_of_what_a_reader_cannot_see():
    bad = re.compile(r"DESIGN\.md|\.\./shared|\b[Ii]ssue #?\d+")
    for base in ("src", "tests", "benchmarks", "docs", "README.md"):
        root = ROOT / base
        files = [root] if root.is_file() else [p for p in root.rglob("*") if p.suffix in {".py", ".md", ".yaml", ".txt"}]
        for p in files:
            if p.name == "test_layout.py":
                continue
            for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
                assert not bad.search(line), f"{p.relative_to(ROOT)}:{i}: {line.strip()[:100]}"


def _layer_table(text: str) -> str:
    lines = text[text.index("| layer | modules | what they hold |"):].splitlines()
    n = next((i for i, line in enumerate(lines) if not line.startswith("|")), len(lines))
    return "\n".join(lines[:n])


def test_readme_layout_is_the_design_of_record():
    # the README's table is the design's, and the design's modules are the ones checked here
    root = SRC.parents[1]
    design = _layer_table((root / "docs" / "design.md").read_text())
    assert _layer_table((root / "README.md").read_text()) == design
    rows = [r.split("|") for r in design.splitlines()[2:]]
    table = {r[1].strip(): {m.strip(" `/") for m in r[2].replace("(with `_scenario_fields`)", ", `_scenario_fields`").split(",")}
             for r in rows}
    for layer, names in LAYERS:
        listed = table[layer]
        assert listed == set(names) - {"__init__", "__main__"}, layer


def test_compiled_modules_cimport_without_a_cycle():
    """The compiled kernels' .pyx/.pxd cimport one another only one way."""
    absolute = re.compile(r"^(?:from\s+trajrisk\.(_ck3?\.\w+)\s+c?import|cimport\s+trajrisk\.(_ck3?\.\w+))", re.M)
    relative = re.compile(r"^from\s+\.(\w+)\s+c?import", re.M)  # a module of the same package
    graph: dict[str, set[str]] = {}
    for path in sorted([*SRC.rglob("*.pyx"), *SRC.rglob("*.pxd")]):
        name = ".".join(path.relative_to(SRC).with_suffix("").parts)
        text = path.read_text()
        package = name.rsplit(".", 1)[0]
        deps = {a or b for a, b in absolute.findall(text)} | {f"{package}.{m}" for m in relative.findall(text)}
        graph.setdefault(name, set()).update(deps - {name})
    assert "_ck._pair2d" in graph and graph["_ck._pair2d"], "the pair driver cimports its methods"
    assert "_ck3._special" in graph["_ck3._plackett3"], "relative cimports are seen"
    state: dict[str, int] = {}

    def visit(n, stack):
        state[n] = 1
        for m in graph.get(n, ()):
            if state.get(m) == 1:
                pytest.fail(f"cimport cycle: {' -> '.join(stack + [m])}")
            if state.get(m) is None:
                visit(m, stack + [m])
        state[n] = 2

    for n in list(graph):
        if state.get(n) is None:
            visit(n, [n])
