"""The public ``ftlab.fit`` API is fully annotated (``ftlab/py.typed`` ships).

Walks the source of every module of ``ftlab.fit`` with ``ast`` (no import,
so lmfit/matplotlib are not loaded) and lists each public top-level
function, and each public method of a public top-level class, whose return
or any parameter (``self``/``cls`` excepted) lacks an annotation.  The
reference is the constructed ground truth "no such function": the list must
be empty.  A sanity check on a snippet built here shows the walker finds the
gaps it is meant to find, so an empty list is not an artefact of the walk.
"""
from __future__ import annotations

import ast
from pathlib import Path

import ftlab.fit

FIT_DIR = Path(ftlab.fit.__file__).parent
#: the public functions named in issue 21, item 9 (the walk must see all of them)
EXPECTED = {
    "laws": {"mehta", "kww", "nowak", "guess_mehta", "guess_kww", "guess_nowak"},
    "core": {"validate", "f_test", "fit_model", "check_expression", "expression_value",
             "fit_law", "compare_laws"},
    "io": {"resolve_table", "auto_columns", "read_tables", "read_series"},
    "global_fit": {"fit_global"},
    "plot": {"plot_fit", "plot_global", "plot_many"},
    "report": {"finite_or_none", "clean", "fmt"},
    "cli": {"register", "run"},
}


def _unannotated(fn: ast.FunctionDef | ast.AsyncFunctionDef, is_method: bool) -> list[str]:
    """Names of fn's parameters without an annotation, plus 'return'."""
    a = fn.args
    params = a.posonlyargs + a.args + a.kwonlyargs
    if is_method and params and not any(
        isinstance(d, ast.Name) and d.id == "staticmethod" for d in fn.decorator_list
    ):
        params = params[1:]  # self / cls
    params += [p for p in (a.vararg, a.kwarg) if p is not None]
    missing = [p.arg for p in params if p.annotation is None]
    if fn.returns is None:
        missing.append("return")
    return missing


def _public_functions(tree: ast.Module) -> list[tuple[str, ast.FunctionDef | ast.AsyncFunctionDef, bool]]:
    out = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
            out.append((node.name, node, False))
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for sub in node.body:
                if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) and not sub.name.startswith("_"):
                    out.append((f"{node.name}.{sub.name}", sub, True))
    return out


def _gaps(source: str, where: str) -> list[str]:
    tree = ast.parse(source, filename=where)
    return [f"{where}: {name}() lacks annotations for {', '.join(miss)}"
            for name, fn, is_method in _public_functions(tree)
            if (miss := _unannotated(fn, is_method))]


def test_walker_finds_constructed_gaps() -> None:
    # ground truth built here: f misses x and its return, g is complete,
    # C.m misses y (self is exempt), _private is not public
    src = (
        "def f(x, y: int): pass\n"
        "def g(x: int, *a: int, **k: str) -> None: pass\n"
        "def _private(x): pass\n"
        "class C:\n"
        "    def m(self, y) -> int: return 1\n"
        "    @staticmethod\n"
        "    def s(z: int) -> int: return z\n"
    )
    assert _gaps(src, "snippet") == [
        "snippet: f() lacks annotations for x, return",
        "snippet: C.m() lacks annotations for y",
    ]


def test_every_public_fit_function_is_annotated() -> None:
    gaps: list[str] = []
    seen: dict[str, set[str]] = {}
    for path in sorted(FIT_DIR.glob("*.py")):
        src = path.read_text(encoding="utf-8")
        gaps += _gaps(src, f"ftlab/fit/{path.name}")
        seen[path.stem] = {n for n, _, m in _public_functions(ast.parse(src)) if not m}
    for mod, names in EXPECTED.items():
        assert names <= seen.get(mod, set()), f"ftlab/fit/{mod}.py: missing {names - seen.get(mod, set())}"
    assert gaps == [], "\n".join(gaps)
