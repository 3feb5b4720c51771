"""The package's architecture, read from its source (issue 20).

The import graph of ``robotmpc`` is built with `ast` from every module,
imports inside functions included, and checked against the layering each
subpackage's ``__init__`` states: dependencies run one way, from the top
(the command line) down to the runtime helpers, and no import circle exists
anywhere. An upward import, or a new module in the package root, fails here.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from fnmatch import fnmatch
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "robotmpc"

# Lowest first: a module may import its own layer and the layers below it.
LAYERS = (
    "_version",
    "runtime",
    "model",
    "problem",
    "native",
    "robots",
    "control",
    "sim",
    "experiments",
    "bench",
    "top",
)
ROOT_MODULES = {
    "__init__": "top",
    "__main__": "top",
    "cli": "top",
    "commands": "top",
    "report": "top",
    "_version": "_version",
}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = _modules()


def _target(name: str) -> str:
    """The module of the graph that ``name`` (a module or a module's attribute) lives in."""
    while name not in MODULES:
        name = name.rsplit(".", 1)[0]
    return name


def _imports(module: str) -> set[str]:
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            names = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in MODULES else mod for a in node.names]
        else:
            continue
        found |= {_target(n) for n in names if n == "robotmpc" or n.startswith("robotmpc.")}
    found.discard(module)
    return found


GRAPH = {m: _imports(m) for m in MODULES}


def layer(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return "top"
    if len(parts) == 2 and parts[1] in ROOT_MODULES:
        return ROOT_MODULES[parts[1]]
    return parts[1]


def test_every_module_belongs_to_a_known_layer():
    unknown = sorted(m for m in MODULES if layer(m) not in LAYERS)
    assert unknown == [], f"modules outside the layers {LAYERS}: {unknown}"


def test_at_most_a_few_modules_remain_in_the_package_root():
    root = sorted(p.stem for p in PACKAGE.glob("*.py"))
    assert set(root) <= set(ROOT_MODULES), f"new root modules: {sorted(set(root) - set(ROOT_MODULES))}"


def test_no_import_runs_against_the_layering():
    rank = {name: i for i, name in enumerate(LAYERS)}
    upward = sorted(
        f"{m} ({layer(m)}) imports {d} ({layer(d)})"
        for m, deps in GRAPH.items()
        for d in deps
        if rank[layer(d)] > rank[layer(m)]
    )
    assert upward == []


def test_the_import_graph_has_no_circle():
    """Tarjan's strongly connected components: any with two or more modules is a circle."""
    index, low, stack, on, circles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(GRAPH[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    assert circles == []


@pytest.mark.parametrize("package", sorted(p.parent.name for p in PACKAGE.glob("*/__init__.py")))
def test_each_subpackage_says_what_it_holds_and_what_it_may_import(package):
    doc = ast.get_docstring(ast.parse((PACKAGE / package / "__init__.py").read_text(encoding="utf-8")))
    assert doc, f"robotmpc/{package}/__init__.py has no docstring"
    assert "May import" in doc, f"robotmpc/{package}/__init__.py does not say what it may import"


def test_the_graph_reader_sees_function_level_imports():
    """The checks above are only as good as the reader: an import inside a
    function is an edge (reproduce imports the robustness study, and
    MuJoCo with it, only when it runs it), and a relative import resolves
    to its module, not to its package."""
    src = MODULES["robotmpc.experiments.reproduce"].read_text(encoding="utf-8")
    assert "\n    from . import robustness as rb\n" in src  # inside _robustness, not at the top
    assert "robotmpc.experiments.robustness" in GRAPH["robotmpc.experiments.reproduce"]
    assert "robotmpc.native.manifest" in GRAPH["robotmpc.native.locate"]


# Directory names that tools take for build output by convention (pytest's default
# norecursedirs holds build and dist; setuptools writes build/ and dist/; Sphinx _build/;
# Cargo and Maven target/; CMake users bin/, obj/, out/; code generators generated/).
OUTPUT_NAMES = {"build", "dist", "_build", "target", "out", "bin", "obj", "generated", "output"}
PACKAGE_DIRS = sorted(p for p in PACKAGE.rglob("*") if p.is_dir() and "__pycache__" not in p.parts)


def test_no_package_directory_has_a_name_tools_take_for_build_output(request):
    """A stage named ``build`` was skipped by ruff's exclude, hidden by the root .gitignore's
    ``build/``, and would have been left out by pytest's default norecursedirs (its doctests
    and any test placed there would never run). Each tool is asked itself."""
    assert PACKAGE_DIRS, "no package directories found"
    norecurse = request.config.getini("norecursedirs")
    named, skipped = _output_like(PACKAGE_DIRS, norecurse)
    assert named == [], f"package directories named like build output: {named}"
    assert skipped == [], f"pytest's norecursedirs {norecurse} would skip {skipped}"


def _output_like(dirs, norecurse) -> tuple[list[str], list[str]]:
    """(directories named like build output, directories pytest's ``norecurse`` patterns skip)."""
    named = [str(d) for d in dirs if d.name.lower() in OUTPUT_NAMES]
    skipped = [str(d) for d in dirs if any(fnmatch(d.name, p) for p in norecurse)]
    return named, skipped


@pytest.mark.parametrize("name", ["build", "dist", "Build", "generated", "_build"])
def test_the_name_check_refuses_a_directory_named_like_build_output(request, tmp_path, name):
    """The check above on a tree holding such a directory (pytest's own patterns)."""
    dirs = [tmp_path / "control", tmp_path / name]
    named, skipped = _output_like(dirs, request.config.getini("norecursedirs"))
    assert named == [str(tmp_path / name)]
    if name in ("build", "dist"):  # pytest's default norecursedirs holds these two
        assert skipped == [str(tmp_path / name)]


def test_git_and_ruff_see_every_file_of_the_package():
    root = PACKAGE.parent
    sources = sorted(str(p.relative_to(root)) for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)
    git = shutil.which("git")
    if git is None or not (root / ".git").exists():
        pytest.skip("not a git checkout")
    ignored = subprocess.run([git, "check-ignore", "--no-index", *sources], cwd=root, capture_output=True, text=True)
    assert ignored.stdout.split() == [], f"the .gitignore hides package sources: {ignored.stdout.split()}"
    ruff = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    if ruff is None:
        pytest.skip("ruff is not installed")
    shown = subprocess.run([ruff, "check", "--show-files", "robotmpc"], cwd=root, capture_output=True, text=True)
    linted = {str(Path(line.strip()).resolve().relative_to(root)) for line in shown.stdout.splitlines() if line.strip()}
    missed = [s for s in sources if s not in linted]
    assert missed == [], f"ruff's configuration leaves out {missed}"
