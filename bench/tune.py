"""``uavbench tune``: hyper-parameter search with Optuna, resumable from its storage.

Each trial builds the planner with sampled settings, trains it for ``--timesteps`` on ``--map`` and scores
it by the mean coverage of a few evaluation episodes (on ``--eval-maps``, default the training map).
The study lives in ``--storage``: a journal file (``*.log``/``*.jsonl``, default) or SQLite (``*.db``).
A killed study resumes where it stopped: trials still marked running from the killed process are marked
failed, and only the missing number of trials is run. ``--write-defaults FILE`` writes the best trial's
settings as a JSON object that ``--set``-style overrides (and experiment files) can use, e.g.
``results/tuned/ppo.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from envs.config import MAX_UAVS, EnvConfig
from planners.atomic import write_text


def space(planner: str) -> dict[str, tuple[Any, ...]]:
    """The search space of a registered planner: its settings dataclass's ``search_space``
    (:mod:`planners.rl.settings`); a one-line ``ValueError`` for a planner that has none."""
    from planners import PLANNERS
    from planners.settings import search_space

    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r} (known: {', '.join(PLANNERS)})")
    out = search_space(PLANNERS[planner])
    if not out:
        tunable = [n for n in PLANNERS if PLANNERS[n].learns and search_space(PLANNERS[n])]
        raise ValueError(f"no search space for planner {planner!r} (tunable: {', '.join(tunable)})")
    return out


def sample(trial: Any, space: dict[str, tuple[Any, ...]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, spec in space.items():
        kind = spec[0]
        if kind == "float":
            out[name] = trial.suggest_float(name, spec[1], spec[2], log=len(spec) > 3 and spec[3])
        elif kind == "int":
            out[name] = trial.suggest_int(name, spec[1], spec[2])
        else:
            out[name] = trial.suggest_categorical(name, spec[1])
    return out


def open_storage(path: str | Path) -> Any:
    """The study's storage; a path that is a folder, a FIFO or a device is refused before Optuna opens it
    (a journal file is appended to, a FIFO would block the open)."""
    import os
    import stat

    import optuna

    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ValueError(f"{p}: --storage: {exc.strerror or exc}") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file (a device, FIFO or socket)"
        raise ValueError(f"{p}: --storage is {kind}; give a journal file (.log) or an SQLite file (.db)")
    from bench.cli.common import check_out

    check_out(p, "file", "--storage")
    p.parent.mkdir(parents=True, exist_ok=True)
    if p.suffix in (".db", ".sqlite", ".sqlite3"):
        return optuna.storages.RDBStorage(f"sqlite:///{p.resolve()}")
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    return JournalStorage(JournalFileBackend(str(p)))


def objective_factory(planner: str, config: EnvConfig, timesteps: int, eval_maps: list[str], episodes: int,
                      seed: int, fixed: dict[str, Any]) -> Any:
    from bench.evaluate import evaluate
    from planners import PLANNERS

    cls = PLANNERS[planner]
    searched = space(planner)

    def objective(trial: Any) -> float:
        params = {**fixed, **sample(trial, searched)}
        p = cls(config, seed=seed, **params).fit(timesteps)
        scores = []
        for m in eval_maps:
            q = p if m == config.map else p.transfer(config.replace(map=m))
            scores.append(np.mean([e.coverage for e in evaluate(q, episodes=episodes, seed=seed).episodes]))
        trial.set_user_attr("fit_s", p.timings.fit_s)
        return float(np.mean(scores))

    return objective


def run_tune(planner: str, trials: int, storage: str | Path, study_name: str | None = None,
             map_name: str = "E1", uavs: int = 3, timesteps: int = 50_000, eval_maps: list[str] | None = None,
             episodes: int = 3, seed: int = 0, fixed: dict[str, Any] | None = None) -> Any:
    """Run (or resume) the study until it has ``trials`` finished trials; returns the study."""
    import optuna
    from optuna.trial import TrialState

    from planners import PLANNERS

    space(planner)
    if trials < 1 or timesteps < 1 or episodes < 1:
        raise ValueError("--trials, --timesteps and --episodes must be >= 1")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    name = study_name or f"{planner}_{map_name}_{uavs}uav"
    cls = PLANNERS[planner]
    cls.check_settings(fixed or {})
    cls.check_budget(timesteps)
    try:
        st = open_storage(storage)
        study = optuna.create_study(study_name=name, storage=st, direction="maximize", load_if_exists=True,
                                    sampler=optuna.samplers.TPESampler(seed=seed))
        for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            st.set_trial_state_values(t._trial_id, TrialState.FAIL)  # left running by a killed process
        done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - a file that is not a study: Optuna and SQLAlchemy raise many types
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise ValueError(f"{storage}: not an Optuna study storage ({type(exc).__name__}: {first})") from None
    todo = max(0, trials - done)
    print(f"study {name}: {done} trials finished, running {todo} more", file=sys.stderr, flush=True)
    if todo:
        obj = objective_factory(planner, EnvConfig(map=map_name, n_uavs=uavs), timesteps,
                                eval_maps or [map_name], episodes, seed, fixed or {})

        def report(study: Any, trial: Any) -> None:
            n = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
            print(f"trial {trial.number}: {trial.value} ({n}/{trials}) {trial.params}", file=sys.stderr, flush=True)

        study.optimize(obj, n_trials=todo, callbacks=[report])
    return study


def write_defaults(study: Any, path: str | Path, planner: str) -> Path:
    """Write the best trial's settings atomically as JSON."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    best = study.best_trial
    data = {"planner": planner, "study": study.study_name, "trial": best.number, "score": best.value,
            "settings": best.params}
    return write_text(p, json.dumps(data, indent=1, sort_keys=True) + "\n")


def add_tune(t: argparse.ArgumentParser) -> None:
    """The options of ``uavbench tune``."""
    from bench.cli.common import add_unreachable_arg, int_in

    t.add_argument("--planner", default="ppo", help="planner to tune: a learner (`uavbench planners`; "
                   "its search space: `uavbench planners NAME`)")
    t.add_argument("--trials", type=int_in(1, 100_000), default=20, help="finished trials wanted in the study")
    t.add_argument("--storage", default="results/tuning/ppo.log",
                   help="journal file (.log/.jsonl) or SQLite (.db); a rerun resumes from it")
    t.add_argument("--study-name", help="default PLANNER_MAP_NuAV")
    t.add_argument("--map", default="E1")
    add_unreachable_arg(t)
    t.add_argument("--uavs", type=int_in(1, MAX_UAVS), default=3)
    t.add_argument("--timesteps", type=int_in(1, 10**10), default=50_000, help="training agent-steps per trial")
    t.add_argument("--eval-maps", nargs="+", help="maps scored after training (default: the training map)")
    t.add_argument("--episodes", type=int_in(1, 100_000), default=3)
    t.add_argument("--seed", type=int_in(0, 2**32 - 1), default=0)
    t.add_argument("--set", action="append", metavar="KEY=VALUE", help="fixed planner setting (repeatable)")
    t.add_argument("--write-defaults", metavar="FILE", help="write the best settings as JSON to FILE")
    t.set_defaults(func=cmd_tune)


def cmd_tune(args: argparse.Namespace) -> int:
    from bench.cli.common import check_out, parse_settings, task_map

    if args.write_defaults:
        check_out(args.write_defaults, "file", "--write-defaults")
    study = run_tune(args.planner, args.trials, args.storage, args.study_name, task_map(args), args.uavs,
                     args.timesteps, args.eval_maps, args.episodes, args.seed, parse_settings(args.set))
    best = study.best_trial
    print(json.dumps({"best_trial": best.number, "score": best.value, "settings": best.params}, sort_keys=True))
    if args.write_defaults:
        print(f"wrote {write_defaults(study, args.write_defaults, args.planner)}", file=sys.stderr)
    return 0
