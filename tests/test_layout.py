"""The package's layering: core -> stages -> backends -> scenes -> lab / cli, no import cycles."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# the layers, lowest first; a module may import its own layer and those before it
LAYERS = [
    "data",
    "core",
    "stages",
    "backends",
    "front",
    "interop",
    "package",
    "scenes",
    "lab",
    "cli",
]
# entry points that choose a backend or a builder by name: above the stages and the glue
FRONT = {
    "bvhlab.trace",
    "bvhlab.gpu_build",
    "bvhlab.warp_binned",
    "bvhlab.render",
    "bvhlab.builders",
}


def module_name(path: Path) -> str:
    if path.parts[len(ROOT.parts)] == "kernels":
        rel = ("bvhlab", "kernels", *path.relative_to(ROOT / "kernels").parts)
    elif path.parts[len(ROOT.parts)] == "data":
        rel = ("bvhlab", "data", *path.relative_to(ROOT / "data").parts)
    else:
        rel = path.relative_to(ROOT).parts
    name = ".".join(rel)[: -len(".py")]
    return name.removesuffix(".__init__")


def layer(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return "package"  # bvhlab/__init__ re-exports from any layer
    if module in FRONT:
        return "front"
    if parts[1] in ("core", "backends", "scenes", "lab", "cli", "data", "interop"):
        return parts[1]
    if parts[1] == "kernels":
        return "backends"
    return "stages"


def imports() -> dict[str, set[str]]:
    graph = {}
    files = [*(ROOT / "bvhlab").rglob("*.py"), *(ROOT / "kernels").rglob("*.py")]
    files += list((ROOT / "data").rglob("*.py")) if (ROOT / "data").is_dir() else []
    known = {module_name(p) for p in files}
    for path in files:
        name = module_name(path)
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(
                        package.split(".")[: len(package.split(".")) - node.level + 1]
                        + ([base] if base else [])
                    )
                for alias in node.names:
                    full = f"{base}.{alias.name}"
                    found.add(full if full in known else base)
            elif isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
        graph[name] = {m for m in found if m in known and m != name}
    return graph


GRAPH = imports()


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_imports_go_down_the_layers_only(module):
    mine = LAYERS.index(layer(module))
    for other in GRAPH[module]:
        assert LAYERS.index(layer(other)) <= mine, (
            f"{module} ({layer(module)}) imports {other} ({layer(other)})"
        )


def test_no_import_cycles():
    state = {}

    def visit(m, path):
        state[m] = "open"
        for other in GRAPH.get(m, ()):
            if other == "bvhlab":
                continue
            if state.get(other) == "open":
                raise AssertionError(" -> ".join([*path, m, other]))
            if other not in state:
                visit(other, [*path, m])
        state[m] = "done"

    for m in GRAPH:
        if m not in state:
            visit(m, [])
