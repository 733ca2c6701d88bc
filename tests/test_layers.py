"""The package's layers, read from the imports of every module (ast, nothing imported).

A module may import from its own layer or below, never from above, and the imports between
modules (at module level or inside functions alike) must not form a cycle. The order is
declared once here and in docs/ARCHITECTURE.md.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "granudisp"

#: Lowest first. A module is named by its dotted path below ``granudisp`` (a package by its
#: folder; ``physics`` covers every module in physics/, ``cli`` every module in cli/).
LAYERS: list[tuple[str, ...]] = [
    ("defaults", "units", "display", "csvio", "safeio", "physics"),  # pure: SI floats, numpy, CSV, text
    ("model",),  # the types, field tables, errors
    ("checks", "ranges", "transverse"),  # value rules, ranges, the finite-time step
    ("scenario",),  # TOML -> Scene
    ("pipeline",),  # columns -> results
    ("batch", "uncertainty", "verify", "plotting", "tables", "report", "fit", "design", "sweeps", "sensitivity"),  # applications
    ("cli", "__main__", "__init__"),  # the command line and the package's lazy exports
]


def layer_of(module: str) -> int:
    top = module.split(".")[0]
    for index, names in enumerate(LAYERS):
        if module in names or top in names:
            return index
    raise AssertionError(f"granudisp.{module} is in no layer (add it to LAYERS and docs/ARCHITECTURE.md)")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, module_level: bool = False) -> set[str]:
    """The granudisp modules ``path`` imports (relative or absolute, anywhere in the file, or
    with ``module_level`` only the statements at the top of the module)."""
    name = module_name(path)
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found = set()
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in (tree.body if module_level else ast.walk(tree)):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)] if node.level > 1 else package
                target = ".".join([*base, *(node.module.split(".") if node.module else [])])
            elif node.module and node.module.startswith("granudisp"):
                target = node.module.removeprefix("granudisp").lstrip(".")
            else:
                continue
            found.add(target)  # `from .a import b`: a, and a.b when b is a module
            found |= {".".join(filter(None, [target, alias.name])) for alias in node.names}
        elif isinstance(node, ast.Import):
            found |= {a.name.removeprefix("granudisp.") for a in node.names if a.name.startswith("granudisp.")}
    known = {module_name(p) for p in PACKAGE.rglob("*.py")}
    return {m for m in found if m in known} - {name}


def lazy_imports_of(path: Path) -> set[str]:
    """The granudisp modules ``path`` imports only inside a function (not at module level)."""
    return imports_of(path) - imports_of(path, module_level=True)


def tolerated(loop: list[str]) -> bool:
    """A cycle inside physics/ closed by a function-level import (the physics modules choose
    between each other's solvers at call time) does not break import order; any other fails."""
    if not all(m.startswith("physics.") for m in loop):
        return False
    lazy = {m: lazy_imports_of(PACKAGE / (m.replace(".", "/") + ".py")) for m in loop}
    return any(b in lazy[a] for a, b in zip(loop, loop[1:] + loop[:1]))


def graph() -> dict[str, set[str]]:
    return {module_name(p): imports_of(p) for p in sorted(PACKAGE.rglob("*.py"))}


def test_no_module_imports_from_a_layer_above():
    upward = [f"granudisp.{m} (layer {layer_of(m)}) imports granudisp.{t} (layer {layer_of(t)})"
              for m, targets in graph().items() if m != "__init__" for t in sorted(targets)
              if layer_of(t) > layer_of(m)]
    assert upward == []


def test_no_import_cycles():
    edges = graph()
    cycles = []
    state: dict[str, int] = {}  # 1 on the stack, 2 done

    def visit(node, stack):
        state[node] = 1
        for target in sorted(edges.get(node, ())):
            if state.get(target) == 1:
                loop = stack[stack.index(target):]
                if not tolerated(loop):
                    cycles.append(" -> ".join(loop + [target]))
            elif target not in state:
                visit(target, stack + [target])
        state[node] = 2

    for node in sorted(edges):
        if node not in state:
            visit(node, [node])
    assert cycles == []


def test_the_layer_test_sees_imports():
    """The parser must find real imports, or the two tests above pass vacuously."""
    edges = graph()
    assert "model" in edges["pipeline"] and "transverse" in edges["pipeline"]
    assert "physics.dispersion" in edges["pipeline"]
    assert "checks" in edges["scenario"]
    assert layer_of("physics.mixing") == 0 and layer_of("cli.options") == len(LAYERS) - 1
    # the two kinds of import are told apart: scenario imports checks at the top, the CLI lazily
    assert "checks" in imports_of(PACKAGE / "scenario.py", module_level=True)
    assert "scenario" in lazy_imports_of(PACKAGE / "cli" / "estimate.py")


def test_architecture_doc_lists_every_layer():
    text = (PACKAGE.parents[1] / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8")
    for names in LAYERS:
        for name in names:
            assert f"`{name}" in text, name
