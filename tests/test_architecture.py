"""The house's rules (ARCHITECTURE.md), checked on the source: no module over about 500 lines of
code, no import circle, no floor importing a floor above it, nothing below the face printing or
drawing.

Everything is read from the files' syntax trees: nothing here imports the package. An import
counts wherever it is written, at the top of a module or inside a function (a lazy import that
"breaks" a circle at run time still ties the two modules together), under ``if TYPE_CHECKING:``
too. ``from a import b`` is an import of the module ``a.b`` if there is one, else of ``a``.
"""

from __future__ import annotations

import ast
import re
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "asami_prob"

#: The most lines of code a module may have (docstrings, comments and blank lines apart): "about
#: 500", with room for a module that is nearly done to grow by a function before it is split.
MAX_CODE_LINES = 520

#: ARCHITECTURE.md's floors, lowest first: a module imports only from its own floor and the floors
#: below. Each entry is a module or a package (all its modules). The package's ``__init__``
#: (the top-level names, served lazily) stands above every floor and no module imports it.
FLOORS = (
    ("1. data", ("log", "screening", "compiling", "version")),
    ("2. models", ("models",)),
    ("3. estimators and domains", ("estimators", "sims")),
    (
        "4. judging and using",
        ("evaluation", "coverage", "diagnostics", "warnings_rules", "timing", "disagreement", "calibration", "prediction",
         "baselines", "validation", "structure", "io", "planning", "experiments"),
    ),
    ("5. the face", ("cli", "plotting")),
)
TOP = "the package's names (asami_prob/__init__.py)"

#: Two packages of one floor that never import each other: an estimator cannot see a simulator, so
#: it cannot see the truth (ARCHITECTURE.md, "The house").
APART = ("estimators", "sims")

#: The modules that may print or draw.
FACE = ("cli", "plotting")


# ---- reading the source ------------------------------------------------------------------------
def code_lines(source: str) -> int:
    """Lines of ``source`` that are code: not blank, not a comment, not inside a docstring."""
    tree = ast.parse(source)
    docstring_lines = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
                docstring_lines.update(range(first.lineno, first.end_lineno + 1))
    return sum(
        1
        for number, line in enumerate(source.splitlines(), 1)
        if line.strip() and not line.strip().startswith("#") and number not in docstring_lines
    )


def modules(root: Path, package: str = PACKAGE) -> dict[str, tuple[Path, bool]]:
    """Every module of ``package`` under ``root``: dotted name to (file, whether it is a package's ``__init__``)."""
    found = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        found[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return found


def import_graph(root: Path, package: str = PACKAGE) -> dict[str, dict[str, int]]:
    """Module to the modules of ``package`` it imports (each with the line of its first import)."""
    known = modules(root, package)

    def owner(name: str) -> str | None:  # the module a dotted name lives in
        while name and name not in known:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, dict[str, int]] = {}
    for name, (path, is_package) in known.items():
        edges = graph.setdefault(name, {})
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    here = name.split(".") if is_package else name.split(".")[:-1]
                    here = here[: len(here) - (node.level - 1)]
                    base = ".".join(here + ([node.module] if node.module else []))
                targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
            else:
                continue
            for target in targets:
                if target == package or target.startswith(package + "."):
                    imported = owner(target)
                    if imported is not None and imported != name:
                        edges.setdefault(imported, node.lineno)
    return graph


def circles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(graph[start]))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, successors = work[-1]
            for successor in successors:
                if successor not in index:
                    index[successor] = low[successor] = len(index)
                    stack.append(successor)
                    on_stack.add(successor)
                    work.append((successor, iter(graph.get(successor, {}))))
                    break
                if successor in on_stack:
                    low[node] = min(low[node], index[successor])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return found


def floor_of(module: str) -> int | None:
    """The floor (0 for the lowest) of a module; ``len(FLOORS)`` for the package's ``__init__``."""
    if module == PACKAGE:
        return len(FLOORS)
    for number, (_, members) in enumerate(FLOORS):
        for member in members:
            prefix = f"{PACKAGE}.{member}"
            if module == prefix or module.startswith(prefix + "."):
                return number
    return None


def _floor_name(number: int) -> str:
    return TOP if number == len(FLOORS) else FLOORS[number][0]


def _in(module: str, member: str) -> bool:
    prefix = f"{PACKAGE}.{member}"
    return module == prefix or module.startswith(prefix + ".")


# ---- the rules ---------------------------------------------------------------------------------
def test_no_module_is_over_about_500_lines_of_code():
    sizes = {name: code_lines(path.read_text(encoding="utf-8")) for name, (path, _) in modules(ROOT).items()}
    over = {name: n for name, n in sorted(sizes.items(), key=lambda item: -item[1]) if n > MAX_CODE_LINES}
    assert not over, f"modules over {MAX_CODE_LINES} lines of code (split them by concern): {over}"


def test_no_two_modules_import_each_other_even_through_others():
    graph = import_graph(ROOT)
    found = circles(graph)
    report = [
        f"{component}: " + "; ".join(
            f"{a} -> {b} (line {graph[a][b]})" for a in component for b in component if b in graph[a]
        )
        for component in found
    ]
    assert not found, "import circles:\n" + "\n".join(report)


def test_every_module_is_on_a_floor():
    unplaced = [name for name in modules(ROOT) if floor_of(name) is None]
    assert not unplaced, f"modules on no floor (add them to FLOORS here and to ARCHITECTURE.md's table): {unplaced}"


def test_no_floor_imports_a_floor_above_it():
    upward = [
        f"{a} ({_floor_name(floor_of(a))}) imports {b} ({_floor_name(floor_of(b))}) on line {line}"
        for a, edges in import_graph(ROOT).items()
        for b, line in edges.items()
        if floor_of(a) is not None and floor_of(b) is not None and floor_of(b) > floor_of(a)
    ]
    assert not upward, "imports that run up the house:\n" + "\n".join(upward)


def test_estimators_and_simulators_do_not_import_each_other():
    across = [
        f"{a} imports {b} on line {line}"
        for a, edges in import_graph(ROOT).items()
        for b, line in edges.items()
        for one, other in (APART, APART[::-1])
        if _in(a, one) and _in(b, other)
    ]
    assert not across, "\n".join(across)


def test_nothing_below_the_face_prints_or_draws():
    found = []
    for name, (path, _) in modules(ROOT).items():
        if name == PACKAGE or any(_in(name, member) for member in FACE):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "print":
                found.append(f"{name}: print() on line {node.lineno}")
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [alias.name for alias in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                if any(n == "matplotlib" or n.startswith("matplotlib.") for n in names):
                    found.append(f"{name}: imports matplotlib on line {node.lineno}")
    assert not found, "\n".join(found)


def test_the_floors_here_are_architecture_md_s():
    """Each module ARCHITECTURE.md's table puts on a floor is on that floor here, and the other way round."""
    text = (ROOT / "ARCHITECTURE.md").read_text(encoding="utf-8")
    documented: dict[str, set[str]] = {}
    for row in re.findall(r"^\| (\d)'?\. [^|]+\|([^|]+)\|", text, flags=re.MULTILINE):
        number, cell = row
        for entry in re.findall(r"`([^`]+)`", cell):
            name = entry.rstrip("/").removesuffix(".py")
            if (ROOT / PACKAGE / entry.rstrip("/")).exists():
                documented.setdefault(FLOORS[int(number) - 1][0], set()).add(name)
    assert documented == {floor: set(members) for floor, members in FLOORS}


# ---- the checks themselves can fail ------------------------------------------------------------
def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, source in files.items():
        path = tmp_path / PACKAGE / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(source), encoding="utf-8")
    return tmp_path


def test_code_lines_leave_out_docstrings_comments_and_blank_lines():
    source = textwrap.dedent('''
        """A module docstring,
        over two lines."""

        import math  # a comment after code counts as code

        # a comment


        def f(x):
            """One line."""
            return math.sqrt(x)


        class C:
            """A class docstring."""

            value = """a string that is not a docstring
            is code"""
        ''')
    assert code_lines(source) == 6  # import, def, return, class, the two lines of the string


def test_a_lazy_import_that_closes_a_circle_is_found(tmp_path):
    root = _package(tmp_path, {
        "__init__.py": "",
        "a.py": "from .b import g\n",
        "b.py": "def g():\n    from . import a  # lazy: no error at run time, still a circle\n",
        "c.py": "from asami_prob.a import g\n",
        "pkg/__init__.py": "from .inner import h\n",
        "pkg/inner.py": "from .. import c\nfrom ..pkg import inner\n",
    })
    graph = import_graph(root)
    assert graph["asami_prob.b"] == {"asami_prob.a": 2}
    assert graph["asami_prob.pkg"] == {"asami_prob.pkg.inner": 1}
    assert graph["asami_prob.pkg.inner"] == {"asami_prob.c": 1}  # its own package's inner is itself
    assert circles(graph) == [["asami_prob.a", "asami_prob.b"]]


def test_an_upward_import_is_on_a_higher_floor():
    assert floor_of("asami_prob.log.reading") == 0 and floor_of("asami_prob.models.bases") == 1
    assert floor_of("asami_prob.estimators.kernels.kalman") == floor_of("asami_prob.sims.aibo") == 2
    assert floor_of("asami_prob.cli.app") == 4 and floor_of(PACKAGE) == len(FLOORS)
    assert floor_of("asami_prob.logging") is None  # a prefix of a name is not its package
    assert floor_of("asami_prob.evaluation") > floor_of("asami_prob.estimators")  # evaluation may import them
