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
