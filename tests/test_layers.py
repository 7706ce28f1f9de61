"""The package's layers: every module imports only from its own layer or those below it,
and no modules import each other in a loop (docs/python.md draws the layout)."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "dempref"

LAYERS = (
    ("errors", "_moved"),
    ("util",),
    ("core",),
    ("domains",),
    ("queries",),
    ("rewards",),
    ("learner_fields", "ranges"),
    ("learner_spec",),
    ("learner",),
    ("users",),
    ("datasets",),
    ("runs",),
    ("simulation",),
    ("learned",),
    ("bench",),
    ("app",),
    ("experiments",),
    ("cli",),
    ("__main__",),
)
"""From the bottom up; a name is a top-level module or folder of ``src/dempref``."""
LAYER = {name: level for level, names in enumerate(LAYERS) for name in names}


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, *, top_level_only: bool = False) -> set[str]:
    """The dempref modules ``path`` imports (``from dempref import x`` counts as
    ``dempref.x``); with ``top_level_only``, only the imports run when it is imported."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "dempref" or node.module.startswith("dempref."):
                for alias in node.names:  # a module imported by name, or names of a module
                    inner = f"{node.module}.{alias.name}"
                    found.add(inner if is_module(inner) else node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("dempref.")}
    return found


def is_module(name: str) -> bool:
    path = SRC.parent.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


MODULES = {
    module_name(p): p for p in SRC.rglob("*.py") if p.name != "__init__.py" or p.parent != SRC
}


def layer_of(module: str) -> int:
    assert module != "dempref", "inside the package, import a name from its module, not the face"
    top = module.split(".")[1]
    assert top in LAYER, f"{module}: its top-level name {top!r} is in no layer of LAYERS"
    return LAYER[top]


@pytest.mark.parametrize("module", sorted(MODULES))
def test_a_module_imports_only_its_layer_and_those_below(module):
    own = layer_of(module)
    above = sorted(t for t in imports(MODULES[module]) if layer_of(t) > own)
    assert not above, f"{module} (layer {own}) imports from a higher layer: {above}"


def test_no_modules_import_each_other_in_a_loop():
    graph = {
        m: {t for t in imports(p, top_level_only=True) if t in MODULES} for m, p in MODULES.items()
    }
    state: dict[str, int] = {}  # 1: on the path, 2: done

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for target in sorted(graph[module]):
            if state.get(target) == 1:
                loop = path[path.index(target) :] + [target] if target in path else [target]
                pytest.fail("modules import each other: " + " -> ".join(loop))
            if target not in state:
                visit(target, [*path, target])
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])


def test_every_top_level_name_has_a_layer():
    names = {p.stem if p.is_file() else p.name for p in SRC.iterdir()}
    names -= {"__init__", "__pycache__", "py", "typed"}
    names = {n for n in names if not n.endswith((".typed", ".egg-info"))}
    missing = sorted(n for n in names if n not in LAYER and (SRC / f"{n}.py").exists())
    missing += sorted(n for n in names if n not in LAYER and (SRC / n / "__init__.py").exists())
    assert not missing, f"add these to LAYERS: {missing}"
