"""Layers that run one way: no module imports a module of a higher layer.

Library (files, profiles, measurement, contact, conicity, the one analysis function,
storage, errors) below application (validation, batch, report, cli). Within each, the
ranks below: a subpackage or module may import those of lower rank only (and itself).
Imports inside functions count as well: they are found by walking the whole syntax tree.
"""

import ast
from functools import lru_cache
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pipeline"

#: Rank of each top-level module or subpackage of ``pipeline``; ``""`` is the package
#: itself (``__version__``).
RANKS = {
    "": 0, "errors": 0, "jit": 0,
    "storage": 1, "profiles": 1, "compiled": 1, "conicity_kernels": 1,
    "io": 2,
    "measurement": 3,
    "contact": 4, "conicity": 4, "limits": 4, "service_limits": 4, "forecast": 4,
    "flags": 5, "roll": 5,
    "analysis": 6,
    "gauge_map": 7,
    # application
    "validation": 10, "batch": 10,
    "report": 11,
    "cli": 12,
}
LIBRARY = {name for name, rank in RANKS.items() if rank < 10}

def _module(path):
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts), path.name == "__init__.py"


def _is_module(name):
    path = PACKAGE.parent.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


@lru_cache(maxsize=None)
def imports():
    """``{(importing module, imported pipeline module)}`` over the package's files."""
    found = set()
    for path in sorted(PACKAGE.rglob("*.py")):
        module, is_package = _module(path)
        package = module if is_package else module.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                # from m import x: the module m.x where x is one, else m
                targets = [f"{target}.{a.name}" if _is_module(f"{target}.{a.name}") else target
                           for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            found.update((module, t) for t in targets if t.split(".")[0] == "pipeline")
    return frozenset(found)


def _top(module):
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def wrong_way(pairs):
    """The pairs whose imported module does not rank below the importing one."""
    bad = set()
    for a, b in pairs:
        ta, tb = _top(a), _top(b)
        if ta == tb:
            continue
        assert ta in RANKS and tb in RANKS, f"{a} -> {b}: give the module a rank in RANKS"
        if RANKS[tb] >= RANKS[ta]:
            bad.add((a, b))
    return bad


def _normalised(pairs):
    """Imported names cut to their module (``pipeline.report.figures.plt`` and the like
    count as the module that holds them: compared on the top-level part)."""
    return {(a, ".".join(b.split(".")[:2])) for a, b in pairs}


def test_no_module_imports_a_higher_layer():
    bad = _normalised(wrong_way(imports()))
    assert not bad, "imports from a lower to a higher layer:\n" + "\n".join(
        f"  {a} imports {b}" for a, b in sorted(bad))


def test_the_library_imports_no_application_module():
    library = {(a, b) for a, b in imports() if _top(a) in LIBRARY}
    bad = {(a, b) for a, b in _normalised(library) if _top(b) not in LIBRARY}
    assert not bad, sorted(bad)


def test_the_check_sees_a_wrong_way_import():
    assert wrong_way({("pipeline.contact", "pipeline.report.figures")}) == {
        ("pipeline.contact", "pipeline.report.figures")}
    assert not wrong_way({("pipeline.report.html", "pipeline.contact")})
    assert ("pipeline.cli", "pipeline.batch.run") in imports()
