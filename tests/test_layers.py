"""The house's rule, held on the import graph (every import, also those inside functions): arrows point down.

app/ may import anything; sim_devices/ imports the core only; the core (gripdrive/ outside app/) imports
neither; no module takes part in an import circle; gripdrive.learner imports numpy and the standard library.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path) -> set[str]:
    """Every module this file imports, resolved to a project module name where it is one."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.add(target)
            out.update(f"{target}.{a.name}" for a in node.names)  # "from pkg import module"
    return out


def graph() -> dict[str, set[str]]:
    files = [p for d in ("gripdrive", "sim_devices") for p in (ROOT / d).rglob("*.py")]
    modules = {module_name(p): p for p in files}
    edges: dict[str, set[str]] = {}
    for mod, path in modules.items():
        targets = set()
        for imp in imports_of(path):
            while imp and imp not in modules:
                imp = imp.rpartition(".")[0]
            if imp and imp != mod:
                targets.add(imp)
        edges[mod] = targets
    return edges


def layer(mod: str) -> str:
    if mod.startswith("gripdrive.app") or mod == "gripdrive.__main__":
        return "app"
    if mod.startswith("sim_devices"):
        return "sim_devices"
    return "core"


def is_package_face(mod: str, target: str) -> bool:
    """``gripdrive.learner`` importing ``gripdrive.learner.agent`` is a package re-exporting its own parts."""
    return target.startswith(mod + ".")


def test_the_core_imports_neither_the_app_nor_the_pretenders_and_sim_devices_not_the_app():
    wrong = []
    for mod, targets in graph().items():
        for t in targets:
            if layer(mod) == "core" and layer(t) != "core":
                wrong.append(f"{mod} -> {t}")
            if layer(mod) == "sim_devices" and layer(t) == "app":
                wrong.append(f"{mod} -> {t}")
    assert not wrong, "arrows running back up: " + ", ".join(sorted(wrong))


def test_no_import_circles():
    edges = {m: {t for t in ts if not is_package_face(m, t) and not is_package_face(t, m)}
             for m, ts in graph().items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []
    sys.setrecursionlimit(10_000)

    def strong(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                strong(w)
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
                circles.append(sorted(component))

    for v in list(edges):
        if v not in index:
            strong(v)
    assert not circles, f"import circles: {circles}"


def test_the_learner_imports_numpy_and_the_standard_library_only():
    allowed = set(sys.stdlib_module_names) | {"numpy", "__future__"}
    for path in (ROOT / "gripdrive" / "learner").rglob("*.py"):
        for imp in imports_of(path):
            top = imp.split(".")[0]
            assert top in allowed or imp.startswith("gripdrive.learner"), f"{path.name} imports {imp}"
