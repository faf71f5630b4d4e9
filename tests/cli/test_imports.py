"""The repository's modules import each other without cycles, and in layers.

The module graph is built from the source, never by importing it: every ``.py`` file under
``ttb_env/``, ``agents/`` and ``benchmarks/`` and the top-level scripts (``train.py``,
``evaluate.py``) is parsed with :mod:`ast`, and every ``import`` / ``from ... import`` statement
anywhere in a file (module level, inside functions: the lazy imports, under ``if`` or ``try``)
that names a module of the repository is an edge.  Relative imports are resolved against the
file's package; ``from P import name`` is an edge to the submodule ``P.name`` when that is a
module of the repository, else to ``P``.  A submodule's implicit import of its parent packages
is not an edge (a package whose ``__init__`` imports its own submodules is not a cycle).  Scripts
outside packages (``benchmarks/*.py``) import their siblings by bare name, as ``sys.path[0]`` is
their folder.

Layers (lower never imports higher): base (``params``, ``io``, ``seeds``, ``comfort``, ``sperling``, ``jit``, ``blas``)
-> physics -> solver -> envs (with ``rollout``) -> benchmark, studies, cli -> agents and the
scripts (``train.py``, ``evaluate.py``, ``benchmarks/``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("ttb_env", "agents")
SCRIPT_DIRS = ("benchmarks",)

#: (layer, module prefixes), lowest first; the package facades ``ttb_env`` and ``agents`` are
#: outside the layering
LAYERS = (
    (0, ("ttb_env.params", "ttb_env.io", "ttb_env.seeds", "ttb_env.comfort", "ttb_env.jit", "ttb_env.blas",
         "ttb_env.line", "ttb_env.ride_comfort", "ttb_env.sperling")),
    (1, ("ttb_env.physics",)),
    (2, ("ttb_env.solver",)),
    (3, ("ttb_env.envs", "ttb_env.rollout")),
    (4, ("ttb_env.benchmark", "ttb_env.studies", "ttb_env.cli")),
    (5, ("agents", "train", "evaluate", "tune", "benchmarks")),
)


# --------------------------------------------------------------------------- the graph


def _module_files() -> dict[str, tuple[Path, bool]]:
    """``{module name: (file, is_package_init)}`` of every module of the repository."""
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            init = parts[-1] == "__init__"
            if init:
                parts = parts[:-1]
            out[".".join(parts)] = (f, init)
    for f in sorted(ROOT.glob("*.py")):
        out[f.stem] = (f, False)
    for d in SCRIPT_DIRS:
        for f in sorted((ROOT / d).glob("*.py")):
            out[f"{d}.{f.stem}"] = (f, False)
    return out


def _imports(tree: ast.AST):
    """``(level, module, names)`` of every import statement of ``tree`` (``names`` None for ``import X``)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield 0, a.name, None
        elif isinstance(node, ast.ImportFrom):
            yield node.level, node.module or "", [a.name for a in node.names]


def _resolve(name: str, modules, script_dir: str | None):
    """The repository module ``name`` (absolute) refers to, or its longest known prefix, or None."""
    if script_dir is not None:  # a script's folder is sys.path[0]: its siblings come first
        sib = f"{script_dir}.{name}"
        parts = sib.split(".")
        for k in range(len(parts), 1, -1):
            if ".".join(parts[:k]) in modules:
                return ".".join(parts[:k])
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in modules:
            return ".".join(parts[:k])
    return None


def _graph():
    """``(edges, raw)``: ``edges[m]`` the repository modules ``m`` imports; ``raw[m]`` every absolute
    module name ``m`` imports (in the repository or not, e.g. ``numpy``, ``agents.baselines``)."""
    files = _module_files()
    modules = set(files)
    edges, raw = {}, {}
    for mod, (path, init) in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        script_dir = mod.split(".")[0] if mod.split(".")[0] in SCRIPT_DIRS else None
        package = mod if init else mod.rpartition(".")[0]
        out, names_seen = set(), set()
        for level, name, names in _imports(tree):
            if level:
                base = package.split(".") if package else []
                if level > 1:
                    base = base[: len(base) - (level - 1)]
                absolute = ".".join(base + ([name] if name else []))
            else:
                absolute = name
            targets = [absolute] if names is None else [f"{absolute}.{n}" if absolute else n for n in names]
            for t in targets:
                names_seen.add(t)
                names_seen.add(absolute)
                r = _resolve(t, modules, None if level else script_dir)
                if r is None and names is not None:
                    r = _resolve(absolute, modules, None if level else script_dir)
                if r is not None and r != mod:
                    out.add(r)
                elif r == mod:
                    out.add(r)  # a module importing itself is a cycle of length 1
        edges[mod] = out
        raw[mod] = names_seen
    return edges, raw


def _sccs(edges):
    """Strongly connected components of the graph (Tarjan, iterative); only those with a cycle."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = set()
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.add(w)
                        if w == v:
                            break
                    if len(comp) > 1 or v in edges.get(v, ()):
                        out.append(frozenset(comp))
    return out


def _cycle_in(comp, edges) -> list[str]:
    """One explicit cycle ``[a, b, ..., a]`` through the component ``comp``."""
    start = min(comp)
    prev, frontier = {start: None}, [start]
    while frontier:  # breadth first inside the component, back to start
        nxt = []
        for v in frontier:
            for w in sorted(edges[v]):
                if w == start:
                    path = [v]
                    while prev[path[-1]] is not None:
                        path.append(prev[path[-1]])
                    return path[::-1] + [start]
                if w in comp and w not in prev:
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    return sorted(comp)


def _describe(comps, edges) -> str:
    return "; ".join(" -> ".join(_cycle_in(c, edges)) for c in comps)


@pytest.fixture(scope="module")
def graph():
    return _graph()


# --------------------------------------------------------------------------- the tests


def test_graph_sees_the_repository(graph):
    """Sanity of the parser: known edges, lazy ones included, are found."""
    edges, _ = graph
    assert "ttb_env.solver.cms" in edges["ttb_env"]                     # from .solver.cms import ...
    assert "ttb_env.comfort" in edges["ttb_env.benchmark.runner"]       # from ..comfort import ...
    assert "ttb_env.io" in edges["ttb_env.params"]                      # lazy, inside save_scenario
    assert "agents.evaluation" in edges["train"]                        # lazy, inside train()
    assert "ttb_env.cli.simulate" in edges["ttb_env.cli"]               # from . import simulate
    assert "benchmarks.bench_env" in edges["benchmarks.compare_builds"]  # sibling script, by bare name


def test_cycle_finder_reports_cycles():
    """The detector itself, on a made-up graph: two cycles (one through three modules), one self-import."""
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"f"}, "f": {"e"}, "g": {"g"}, "h": {"a"}}
    comps = sorted(_sccs(edges), key=min)
    assert comps == [frozenset("abc"), frozenset("ef"), frozenset("g")]
    assert _describe(comps, edges) == "a -> b -> c -> a; e -> f -> e; g -> g"
    assert _sccs({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles(graph):
    """No import cycle anywhere in the repository, lazy imports included."""
    edges, _ = graph
    cycles = _sccs(edges)
    assert not cycles, f"import cycles: {_describe(cycles, edges)}"


def test_ttb_env_does_not_import_agents_or_scripts(graph):
    """``ttb_env`` is the lower layer: it never imports ``agents``, ``train``, ``evaluate`` or ``benchmarks``
    (the benchmark takes the policies it is given)."""
    _, raw = graph
    upper = ("agents", "train", "evaluate", "benchmarks")
    bad = sorted((m, name) for m, names in raw.items() if m == "ttb_env" or m.startswith("ttb_env.")
                 for name in names if name.split(".")[0] in upper)
    assert not bad, f"ttb_env imports the layers above it: {bad}"


def _layer(mod: str):
    for level, prefixes in LAYERS:
        if any(mod == p or mod.startswith(p + ".") for p in prefixes):
            return level
    return None


def test_layers(graph):
    """No module imports a module of a higher layer (module docstring)."""
    edges, _ = graph
    unplaced = sorted(m for m in edges if m.startswith("ttb_env.") and _layer(m) is None)
    assert not unplaced, f"modules without a layer (add them to LAYERS): {unplaced}"
    bad = sorted((m, t) for m, ts in edges.items() for t in ts
                 if _layer(m) is not None and _layer(t) is not None and _layer(t) > _layer(m))
    assert not bad, f"imports of a higher layer (importer, imported): {bad}"
