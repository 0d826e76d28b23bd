"""The house keeps its layout: the wings import one way, only each other's public names, and
no modules import each other in a circle."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "hypoid_jax"
# Each wing may import the wings of lower rank only (equal rank: siblings, no imports).
RANK = {
    "model": 0,
    "engine": 1,
    "continuation": 2,
    "response": 3,
    "diagram": 4,
    "study": 4,
    "design": 4,
    "operating_map": 5,
    "cli": 6,
}
ISOLATED = {"reference"}  # the independent implementation imports no other wing
WINGS = set(RANK) | ISOLATED


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def _imports(name: str, path: Path, top_level_only: bool = False):
    """(imported module, imported names, line) for every import of a hypoid_jax module."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    nodes = tree.body if top_level_only else ast.walk(tree)
    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if module.split(".")[0] == "hypoid_jax":
                yield module, [a.name for a in node.names], node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "hypoid_jax":
                    yield a.name, [], node.lineno


def _wing(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in WINGS else None


def test_every_module_lives_in_a_wing():
    loose = [
        name
        for name, path in _modules()
        if _wing(name) is None and name not in ("hypoid_jax", "hypoid_jax.scipy_reference")
    ]
    assert not loose, f"modules outside the wings: {loose}"


def test_wings_import_one_way_and_only_public_names():
    wrong = []
    for name, path in _modules():
        here = _wing(name)
        if here is None:
            continue
        for module, names, line in _imports(name, path):
            there = _wing(module)
            where = f"{path.relative_to(PACKAGE.parent)}:{line}"
            if there == here:
                continue
            if there is None:
                wrong.append(f"{where}: imports the package itself ({module})")
                continue
            # A wing is used through its __init__ (hypoid_jax.<wing>), by its public names.
            if module != f"hypoid_jax.{there}":
                wrong.append(f"{where}: imports {module}, inside the {there} wing")
            private = [n for n in names if n.startswith("_")]
            if private:
                wrong.append(f"{where}: imports private names {private} of the {there} wing")
            if here in ISOLATED or there in ISOLATED or RANK[there] >= RANK[here]:
                wrong.append(f"{where}: the {here} wing imports the {there} wing")
    assert not wrong, "\n".join(wrong)


def test_no_import_circle_between_modules():
    # Imports at module level, which run at import time (a circle there breaks imports, or
    # works only by the order they happen to run in). Imports inside functions are lazy.
    graph = {}
    known = dict(_modules())
    for name, path in known.items():
        edges = set()
        for module, names, _ in _imports(name, path, top_level_only=True):
            targets = [f"{module}.{n}" for n in names if f"{module}.{n}" in known] or [module]
            edges.update(t for t in targets if t in known and t != name)
        graph[name] = edges
    state, stack, circles = {}, [], []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                circles.append(stack[stack.index(nxt) :] + [nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)
    assert not circles, "import circles:\n" + "\n".join(" -> ".join(c) for c in circles)


def test_the_checks_see_the_imports():
    # The parser must find imports, or the tests above could pass on nothing.
    engine_flow = PACKAGE / "engine" / "_flow.py"
    found = {m for m, _, _ in _imports("hypoid_jax.engine._flow", engine_flow)}
    assert "hypoid_jax.model" in found and "hypoid_jax.engine._solver" in found
