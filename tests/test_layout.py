"""The package layering: envs knows nothing of planners or bench, planners nothing of bench."""

import ast
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BELOW = {"envs": ("planners", "bench"), "planners": ("bench",)}
#: known exceptions, each with its reason (none: the exact solver's table command, which flies the planners
#: through bench.evaluate, is bench/optimum.py)
ALLOWED: set[tuple[str, str]] = set()


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module.split(".")[0])
    return out


def test_no_import_runs_up_the_layers():
    bad = [f"{f.relative_to(ROOT)} imports {top}" for pkg, above in BELOW.items()
           for f in sorted((ROOT / pkg).rglob("*.py")) for top in _imports(f) & set(above)
           if (f.relative_to(ROOT).as_posix(), top) not in ALLOWED]
    assert not bad, bad


def test_a_live_frame_shades_the_cells_not_seen_yet():
    from envs.config import EnvConfig
    from envs.render import UNSEEN, frame_rgb
    from envs.sim import CoverageSim

    known, unknown = (CoverageSim(EnvConfig(map="E2", sensing=s), 1, seed=0) for s in ("known", 1))
    for sim in (known, unknown):
        sim.reset(seed=0)
    a, b = frame_rgb(known, cell=8), frame_rgb(unknown, cell=8)
    assert a.shape == b.shape and (a != b).any()
    far = b[-30, -6].astype(int)  # the bottom-right cell: far from the starts, not seen at r = 1
    assert np.abs(far - np.array(UNSEEN)).sum() < np.abs(a[-30, -6].astype(int) - np.array(UNSEEN)).sum()


#: compiled kernels kept whole: splitting a numba loop costs speed (each says so in a comment)
LONG_KERNELS = {("envs/_kernel.py", "step_kernel"), ("planners/tours/kernels.py", "evaluate_kernel")}


def test_no_file_over_400_lines_and_no_function_over_80():
    long_files, long_funcs = [], []
    for pkg in ("envs", "planners", "bench"):
        for f in sorted((ROOT / pkg).rglob("*.py")):
            rel, src = f.relative_to(ROOT).as_posix(), f.read_text()
            if src.count("\n") > 400:
                long_files.append(f"{rel}: {src.count(chr(10))} lines")
            for node in ast.walk(ast.parse(src)):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and (rel, node.name) not in LONG_KERNELS:
                    n = (node.end_lineno or node.lineno) - node.lineno + 1
                    if n > 80:
                        long_funcs.append(f"{rel}:{node.lineno} {node.name}: {n} lines")
    assert not long_files and not long_funcs, long_files + long_funcs


PACKAGES = ("envs", "planners", "bench")


def _module_names() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            name = f.relative_to(ROOT).with_suffix("").as_posix().replace("/", ".")
            out[name.removesuffix(".__init__")] = f
    return out


def _runtime_nodes(tree: ast.AST) -> list[ast.AST]:
    """Every node but the bodies of ``if TYPE_CHECKING:`` (imports for annotations only never run)."""
    out, todo = [], [tree]
    while todo:
        node = todo.pop()
        out.append(node)
        if isinstance(node, ast.If) and ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING"):
            todo.extend(node.orelse)
            continue
        todo.extend(ast.iter_child_nodes(node))
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the modules of envs/, planners/ and bench/ it imports, at module level or inside a function
    (``from a.b import c`` is an edge to the module ``a.b.c`` where that is one, else to ``a.b``)."""
    mods = _module_names()

    def known(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for name, f in mods.items():
        pkg = name if f.name == "__init__.py" else name.rpartition(".")[0]
        edges: set[str | None] = set()
        for node in _runtime_nodes(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                edges |= {known(a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                edges |= {known(f"{base}.{a.name}") if f"{base}.{a.name}" in mods else known(base) for a in node.names}
        graph[name] = {e for e in edges if e and e != name}
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                group = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    group.append(w)
                    if w == v:
                        break
                if len(group) > 1:
                    cycles.append(sorted(group))
    return cycles


def test_no_import_circle_anywhere():
    cycles = import_cycles(import_graph())
    assert not cycles, "\n".join(" <-> ".join(c) for c in cycles)


def test_the_circle_finder_finds_a_circle():
    assert import_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert import_cycles({"a": {"b"}, "b": set()}) == []


#: bench's inner layers, lowest first (bench/__init__.py says what each holds): a module imports from its own
#: part and the layers below only; ``python -m`` entry points (``__main__``) stand above them all
BENCH_LAYERS = (("cli.common", "stats"), ("evaluate", "render"), ("validation", "optimum"), ("recipes",),
                ("experiment",), ("results",), ("run", "speed", "export", "tune"), ("check", "report"),
                ("studies",), ("cli",))


def _bench_part(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "bench" or len(parts) < 2:
        return None
    return "cli.common" if parts[1:3] == ["cli", "common"] else parts[1]


def test_bench_keeps_its_inner_layers():
    rank = {part: i for i, layer in enumerate(BENCH_LAYERS) for part in layer}
    bad, unplaced = [], []
    for module, targets in sorted(import_graph().items()):
        part = _bench_part(module)
        script = not (ROOT / module.replace(".", "/")).parent.joinpath("__init__.py").exists()  # beside its data
        if part is None or module.endswith("__main__") or script:
            continue
        if part not in rank:
            unplaced.append(module)
            continue
        for target in sorted(targets):
            other = _bench_part(target)
            if other is not None and other != part and rank.get(other, len(rank)) >= rank[part]:
                bad.append(f"{module} ({part}) imports {target} ({other})")
    assert not unplaced and not bad, unplaced + bad
