"""Layers that run one way: no module imports a module of a higher layer.

The folders of ``pipeline`` are the layers. The library (errors and tables; profiles and
rules; io; measurement; engine; app) lies below the jobs (validation, batch), the reports and
the command line. Within the engine the modules have ranks of their own. A module may import
those of lower rank only (and its own folder). Imports inside functions count as well: they
are found by walking the whole syntax tree.
"""

import ast
from functools import lru_cache
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pipeline"

#: Rank of each folder (or top-level module) of ``pipeline``. ``""``, the package itself, is
#: its public face: it re-exports the library and sits above it, so no library module may
#: import it.
RANKS = {
    "errors": 0, "tables": 0, "jit": 0, "stages": 0,
    "profiles": 1, "rules": 1,
    "io": 2,
    "measurement": 3,
    "engine": 4,
    "app": 5,
    "": 6,
    # jobs, reports and the command line
    "validation": 10, "batch": 10,
    "report": 11,
    "cli": 12,
}
#: Rank of each module of ``pipeline.engine``, in the order data flows.
ENGINE_RANKS = {
    "kernels": 0, "defaults": 0, "setup": 1, "contact": 2, "conicity": 2, "roll": 3,
    "flags": 3, "analysis": 4, "gauge_map": 5,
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
        if ta == tb == "engine":
            ea, eb = _engine_module(a), _engine_module(b)
            if ea and eb and ea != eb and ENGINE_RANKS[eb] >= ENGINE_RANKS[ea]:
                bad.add((a, b))
            continue
        if ta == tb:
            continue
        assert ta in RANKS and tb in RANKS, f"{a} -> {b}: give the module a rank in RANKS"
        if RANKS[tb] >= RANKS[ta]:
            bad.add((a, b))
    return bad


def _engine_module(module):
    """The engine module (or ``kernels``) that ``pipeline.engine.<name>...`` belongs to, or
    None for the engine package itself."""
    parts = module.split(".")
    if len(parts) < 3:
        return None
    assert parts[2] in ENGINE_RANKS, f"{module}: give it a rank in ENGINE_RANKS"
    return parts[2]


def _normalised(pairs):
    """Imported names cut to their module (``pipeline.report.figures.plt`` and the like
    count as the module that holds them: compared on the folder, and within the engine on
    its module)."""
    return {(a, ".".join(b.split(".")[:3 if _top(b) == "engine" else 2])) for a, b in pairs}


def test_no_module_imports_a_higher_layer():
    bad = _normalised(wrong_way(imports()))
    assert not bad, "imports from a lower to a higher layer:\n" + "\n".join(
        f"  {a} imports {b}" for a, b in sorted(bad))


def test_the_library_imports_no_application_module():
    library = {(a, b) for a, b in imports() if _top(a) in LIBRARY}
    bad = {(a, b) for a, b in _normalised(library) if _top(b) not in LIBRARY}
    assert not bad, sorted(bad)


def test_the_check_sees_a_wrong_way_import():
    assert wrong_way({("pipeline.engine.contact", "pipeline.report.figures")}) == {
        ("pipeline.engine.contact", "pipeline.report.figures")}
    assert not wrong_way({("pipeline.report.fleet", "pipeline.engine.contact")})
    assert ("pipeline.cli", "pipeline.batch.run") in imports()


def test_every_folder_has_a_rank():
    folders = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
               if (p.suffix == ".py" and p.stem != "__init__")
               or (p / "__init__.py").is_file()}
    assert folders == set(RANKS) - {""}
    engine = {p.stem if p.is_file() else p.name for p in (PACKAGE / "engine").iterdir()
              if (p.suffix == ".py" and p.stem != "__init__") or (p / "__init__.py").is_file()}
    assert engine == set(ENGINE_RANKS)


def test_the_check_sees_a_wrong_way_import_inside_the_engine():
    assert wrong_way({("pipeline.engine.setup", "pipeline.engine.conicity")})
    assert not wrong_way({("pipeline.engine.flags", "pipeline.engine.kernels.contact")})
