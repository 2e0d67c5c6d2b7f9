"""The package's layers (docs/architecture.md): every import points down, the docs' graph is true.

The import graph is built with `ast` from every `pipevision/**/*.py`:

- every `import pipevision...` and `from ... import ...` (absolute or relative), at module level
  or inside a function or class: a lazy import inside a function is still a dependency;
- `from pipevision.a import b` is an import of the module `pipevision.a.b` when that is a module,
  else of `pipevision.a`;
- a string that names a module of the package (the `_LAZY` tables of names loaded on first use
  with `importlib.import_module`) is an import of that module too;
- NOT the imports in the body of an `if TYPE_CHECKING:` block (their `else:` branch counts): they
  never run, they only name types for annotations, which `from __future__ import annotations`
  leaves unevaluated. (So a lower layer may name an upper layer's type in an annotation; none
  does today except the facade `pipevision/__init__.py`.)

Modules map to packages by `PACKAGE_OF` (the longest matching prefix) and packages to floors by
`LAYERS`: a package may import packages on lower floors only, never one on its own floor or
above. `pipevision/__init__.py` is the facade (`api`, the top floor): it loads the public names
lazily from every floor, and no module imports it (`from pipevision import X` of a name that is
not a module would hide an upward import behind the facade).
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE_DIR = REPO / "pipevision"
ARCHITECTURE_MD = REPO / "docs" / "architecture.md"

# The floors, bottom first: the same as docs/architecture.md ("The layers" and its graph).
LAYERS: tuple[tuple[str, ...], ...] = (
    ("core",),
    ("vision",),
    ("io", "calibration"),
    ("control",),
    ("sim",),
    ("mission",),
    ("runs",),
    ("cli",),
    ("api",),
)
FLOOR = {pkg: i for i, floor in enumerate(LAYERS) for pkg in floor}

# module (or module prefix) -> package; the longest prefix wins.
PACKAGE_OF: dict[str, str] = {
    "pipevision": "api",  # the facade: __init__.py, only that module (see _package)
    "pipevision.__main__": "cli",
    **{
        f"pipevision.{name}": "core"
        for name in (
            "array_cache",
            "calib_files",
            "camera",
            "dataclass_yaml",
            "errors",
            "housing",
            "jit_cache",
            "json_types",
            "lens",
            "lens_kernel",
            "output_lock",
            "package_data",
            "pipe_spec",
            "projection",
            "provenance",
            "robot",
            "robot_protocol",
            "stereo",
            "transforms",
            "user_files",
            "vehicle_params",
        )
    },
    **{
        f"pipevision.{name}": name
        for name in ("vision", "io", "calibration", "control", "sim", "mission", "runs", "cli")
    },
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES: dict[str, Path] = {_module_name(p): p for p in sorted(PACKAGE_DIR.rglob("*.py"))}


def _package(module: str) -> str | None:
    """The package of a module by the longest prefix of PACKAGE_OF, None when unmapped."""
    if module == "pipevision":
        return "api"
    parts = module.split(".")
    for n in range(len(parts), 1, -1):
        pkg = PACKAGE_OF.get(".".join(parts[:n]))
        if pkg is not None:
            return pkg
    return None


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _runtime_nodes(tree: ast.AST) -> list[ast.AST]:
    """Every node of the tree except those inside the body of an `if TYPE_CHECKING:`."""
    out: list[ast.AST] = []
    stack: list[ast.AST] = [tree]
    while stack:
        node = stack.pop()
        out.append(node)
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))
    return out


def _absolute(module: str, path: Path, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(module: str) -> set[str]:
    """The package's modules that `module` imports (see the module docstring for what counts)."""
    path = MODULES[module]
    found: set[str] = set()
    for node in _runtime_nodes(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            target = _absolute(module, path, node)
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.add(sub if sub in MODULES else target)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            if node.value in MODULES and node.value != module and "." in node.value:
                found.add(node.value)
    return {m for m in found if m == "pipevision" or m.startswith("pipevision.")}


def module_graph() -> dict[str, set[str]]:
    return {m: imports_of(m) for m in MODULES}


def package_graph() -> dict[str, set[str]]:
    """package -> the other packages it imports."""
    graph: dict[str, set[str]] = defaultdict(set)
    for module, targets in module_graph().items():
        a = _package(module)
        for t in targets:
            b = _package(t)
            if a is not None and b is not None and a != b:
                graph[a].add(b)
    return dict(graph)


def test_every_module_has_a_layer():
    unmapped = [m for m in MODULES if _package(m) not in FLOOR]
    assert not unmapped, f"add these modules to PACKAGE_OF (and the docs' layers): {unmapped}"


MAX_MODULE_LINES = 400  # one concept per module: past this, split it


def test_no_module_is_longer_than_the_limit():
    long = {
        str(path.relative_to(REPO)): n
        for path in sorted(PACKAGE_DIR.rglob("*.py"))
        if (n := len(path.read_text().splitlines())) > MAX_MODULE_LINES
    }
    assert not long, f"modules over {MAX_MODULE_LINES} lines (split them): {long}"


def test_the_graph_sees_lazy_and_relative_imports():
    """Sanity of the parser: a function-level import and a `_LAZY` string are edges."""
    graph = module_graph()
    assert "pipevision.runs.cluster" in graph["pipevision.runs.campaign"]  # inside a function
    assert "pipevision.calibration.workflow" in graph["pipevision.calibration"]  # _LAZY string
    assert "pipevision.lens" in graph["pipevision.camera"]  # `from pipevision import lens`
    assert "pipevision.robot" not in graph["pipevision.robot_protocol"]  # TYPE_CHECKING only


def test_imports_only_point_down():
    upward = [
        f"{m} ({_package(m)}) -> {t} ({_package(t)})"
        for m, targets in module_graph().items()
        for t in sorted(targets)
        if _package(m) != _package(t) and FLOOR[_package(t)] >= FLOOR[_package(m)]  # type: ignore[index]
    ]
    assert not upward, "imports that run up (or across) the layers:\n" + "\n".join(upward)


def test_no_two_packages_import_each_other():
    graph = package_graph()
    cycles = sorted(
        {tuple(sorted((a, b))) for a, bs in graph.items() for b in bs if a in graph.get(b, ())}
    )
    assert not cycles, f"packages importing each other: {cycles}"


def _subpackage(module: str) -> str | None:
    """`pipevision.PKG.SUB` when the module is in a sub-package of a package, else None."""
    parts = module.split(".")
    if len(parts) >= 3 and (REPO.joinpath(*parts[:3])).is_dir():
        return ".".join(parts[:3])
    return None


def test_no_two_subpackages_of_a_package_import_each_other():
    """E.g. sim/render and sim/plant, io/bags, io/stream and io/rerun, vision/image/edges/pose."""
    graph: dict[str, set[str]] = defaultdict(set)
    for module, targets in module_graph().items():
        a = _subpackage(module)
        for t in targets:
            b = _subpackage(t)
            if a and b and a != b and a.split(".")[1] == b.split(".")[1]:
                graph[a].add(b)
    cycles = sorted(
        {tuple(sorted((a, b))) for a, bs in graph.items() for b in bs if a in graph.get(b, ())}
    )
    assert not cycles, f"sub-packages importing each other: {cycles}"


def _mermaid_edges(text: str) -> set[tuple[str, str]]:
    """The arrows of the first ```mermaid block: `A --> B`, `A & B --> C & D`, chains."""
    block = re.search(r"```mermaid\n(.*?)```", text, re.S)
    assert block, f"{ARCHITECTURE_MD} has no ```mermaid block"
    edges: set[tuple[str, str]] = set()
    for raw in block.group(1).splitlines():
        line = re.sub(r'\[[^\]]*\]|"[^"]*"', "", raw.split("%%")[0]).strip()
        if "-->" not in line:
            continue
        groups = [[n.strip() for n in part.split("&") if n.strip()] for part in line.split("-->")]
        for left, right in zip(groups, groups[1:], strict=False):
            edges.update((a, b) for a in left for b in right)
    return edges


def _docs_layers(text: str) -> list[tuple[str, ...]]:
    """The rows of the docs' layer table (`| floor | packages |`), bottom first."""
    rows = re.findall(r"^\| (\d+) \| ([^|]+) \|", text, re.M)
    assert rows, f"{ARCHITECTURE_MD} has no layer table (| floor | packages | ...)"
    by_floor = {int(n): tuple(re.findall(r"`(\w+)`", pkgs)) for n, pkgs in rows}
    return [by_floor[i] for i in sorted(by_floor)]


def test_the_docs_graph_is_the_package_graph():
    text = ARCHITECTURE_MD.read_text()
    drawn = _mermaid_edges(text)
    real = {(a, b) for a, bs in package_graph().items() for b in bs}
    assert drawn == real, (
        f"docs/architecture.md's graph: missing {sorted(real - drawn)}, "
        f"not in the code {sorted(drawn - real)}"
    )
    assert _docs_layers(text) == list(LAYERS)


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("A --> B", {("A", "B")}),
        ('A & B --> C\n  C["the c"] --> D', {("A", "C"), ("B", "C"), ("C", "D")}),
        ("A --> B & C --> D", {("A", "B"), ("A", "C"), ("B", "D"), ("C", "D")}),
        ("A  %% --> B", set()),
    ],
)
def test_mermaid_parser(source, expected):
    assert _mermaid_edges(f"```mermaid\ngraph LR\n{source}\n```\n") == expected
