"""The package layout holds: imports run one way, no file imports itself back, and imports inside
functions are only for optional or slow dependencies, each saying so.

Every module of the five packages is parsed with ast; imports at module level, inside functions and
under ``if TYPE_CHECKING:`` all count. The direction (README, "Architecture"):

    gear_twin (the application)  ->  benchgen  ->  sim_checks  ->  twin  ->  gear.io, gear.maths
                                 ->  gear (every stage)

- ``gear`` imports no other package of the project;
- ``twin`` imports only ``gear.io``, ``gear.maths`` and ``gear.errors`` of the core, never a stage;
- ``sim_checks`` imports the contract modules of ``twin`` and ``gear.io`` / ``gear.maths``;
- ``benchgen`` imports ``twin``, ``sim_checks.render`` and ``gear.io`` / ``gear.maths``;
- inside ``gear``, ``gear.io``, ``gear.render``, ``gear.maths`` and ``gear.errors`` are leaves.
"""
from __future__ import annotations

import ast
import os
from dataclasses import dataclass

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = ("gear", "twin", "sim_checks", "benchgen", "gear_twin")
CORE_LEAVES = ("gear.io", "gear.maths", "gear.errors")
TWIN_CONTRACT = ("twin.model", "twin.layout", "twin.report", "twin.settings", "twin.sim")
"""The modules of twin that describe an asset (model, folder layout, export report, settings) or load one
into a simulator: what validation may read."""
LAZY_OK = ("gsplat", "coacd", "viser", "open3d", "segment_anything", "ray", "gymnasium", "yourdfpy", "torch",
           "imageio")
"""Third-party modules that may be imported inside a function: optional extras, or slow to import."""
LAZY_WORDS = ("optional", "slow")


def _allowed(src: str, dst: str) -> bool:
    """May module ``src`` import project module ``dst``?"""
    top_s, top_d = src.split(".")[0], dst.split(".")[0]
    if top_s == "gear_twin":
        return True
    within = lambda names: any(dst == n or dst.startswith(n + ".") for n in names)  # noqa: E731
    if top_s == "gear":
        if top_d != "gear":
            return False
        for leaf in ("gear.io", "gear.render"):
            if src == leaf or src.startswith(leaf + "."):
                return within((leaf, "gear.maths", "gear.errors"))
        if src in ("gear.maths", "gear.errors"):
            return within(("gear.maths", "gear.errors"))
        return True
    if top_s == "twin":
        return top_d == "twin" or within(CORE_LEAVES)
    if top_s == "sim_checks":
        return top_d == "sim_checks" or within(TWIN_CONTRACT + CORE_LEAVES)
    if top_s == "benchgen":
        return top_d in ("benchgen", "twin") or within(("sim_checks.render",) + CORE_LEAVES)
    return False


@dataclass(frozen=True)
class Imp:
    src: str
    """Importing module."""
    dst: str
    """Imported module (project module, resolved; or a third-party top-level name)."""
    line: int
    in_function: bool
    comment: str
    """The import line's comment and the comment line just above it."""


def _modules() -> dict[str, str]:
    out = {}
    for pkg in PACKAGES:
        for d, _, files in os.walk(os.path.join(ROOT, pkg)):
            for f in files:
                if f.endswith(".py"):
                    path = os.path.join(d, f)
                    rel = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
                    out[rel[: -len(".__init__")] if rel.endswith(".__init__") else rel] = path
    return out


def _imports(mods: dict[str, str]) -> list[Imp]:
    out = []
    for mod, path in mods.items():
        with open(path) as f:
            text = f.read()
        lines = text.splitlines()
        is_pkg = path.endswith("__init__.py")

        def resolve(node) -> list[str]:
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                base = node.module or ""
                if node.level:
                    parts = mod.split(".")
                    parts = parts[: len(parts) - node.level + (1 if is_pkg else 0)]
                    base = ".".join(parts + ([base] if base else []))
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            res = []
            for n in names:
                if n.split(".")[0] not in PACKAGES:
                    res.append(n.split(".")[0])
                    continue
                while n and n not in mods:
                    n = n.rpartition(".")[0]
                if n:
                    res.append(n)
            return res

        def walk(node, in_fn: bool) -> None:
            for child in ast.iter_child_nodes(node):
                fn = in_fn or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
                if isinstance(child, (ast.Import, ast.ImportFrom)):
                    here = lines[child.lineno - 1]
                    above = lines[child.lineno - 2] if child.lineno > 1 else ""
                    comment = (here.partition("#")[2] + " " + (above.strip() if above.strip().startswith("#") else ""))
                    for dst in resolve(child):
                        if dst != mod:
                            out.append(Imp(mod, dst, child.lineno, in_fn, comment.lower()))
                walk(child, fn)

        walk(ast.parse(text, path), False)
    return out


MODS = _modules()
IMPORTS = _imports(MODS)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges.get(root, ()))))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    x = stack.pop()
                    on.discard(x)
                    comp.append(x)
                    if x == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_the_layout_is_read():
    assert {"gear.reconstruct", "twin.export", "sim_checks.validate", "benchgen.synth", "gear_twin.cli"} <= set(MODS)
    assert any(i.src == "twin.export" and i.dst == "twin.model" for i in IMPORTS)


def test_no_import_circle_between_files():
    edges: dict[str, set[str]] = {}
    for i in IMPORTS:
        if i.dst in MODS:
            edges.setdefault(i.src, set()).add(i.dst)
    cycles = _cycles(edges)
    assert not cycles, "import circles (counting imports inside functions and under TYPE_CHECKING):\n" + "\n".join(
        " <-> ".join(c) for c in cycles)


def test_imports_run_one_way():
    bad = sorted({f"{i.src}:{i.line} imports {i.dst}" for i in IMPORTS if i.dst in MODS and not _allowed(i.src, i.dst)})
    assert not bad, "imports against the direction in this file's docstring:\n" + "\n".join(bad)


def test_imports_inside_functions_are_for_optional_or_slow_dependencies():
    bad = []
    for i in IMPORTS:
        if not i.in_function:
            continue
        lazy_cli = i.src.startswith("gear_twin.cli") and i.dst in MODS  # commands load their stages on use
        if not (i.dst in LAZY_OK or lazy_cli):
            bad.append(f"{i.src}:{i.line} imports {i.dst} inside a function")
        elif not any(w in i.comment for w in LAZY_WORDS):
            bad.append(f"{i.src}:{i.line} imports {i.dst} inside a function without saying why ('# optional: ...' / "
                       "'# slow: ...')")
    assert not bad, "\n".join(sorted(set(bad)))


@pytest.mark.parametrize("src,dst,ok", [
    ("gear.em.schedule", "twin.model", False), ("twin.export", "gear.em.schedule", False),
    ("twin.export", "gear.io.result", True), ("sim_checks.validate", "twin.export", False),
    ("sim_checks.validate", "twin.model", True), ("gear.io.loader", "gear.recon.fit", False),
    ("benchgen.synth", "sim_checks.render", True), ("benchgen.synth", "sim_checks.validate", False),
    ("gear_twin.build", "sim_checks.validate", True), ("gear.render.api", "gear.io.types", False)])
def test_the_direction_rule_itself(src, dst, ok):
    assert _allowed(src, dst) is ok


def test_no_file_over_400_lines():
    long = []
    for path in list(MODS.values()) + [os.path.join(ROOT, "tests", f) for f in os.listdir(os.path.join(ROOT, "tests"))
                                       if f.endswith(".py")]:
        with open(path) as f:
            n = sum(1 for _ in f)
        if n > 400:
            long.append(f"{os.path.relpath(path, ROOT)}: {n} lines")
    assert not long, "\n".join(long)
