"""Model files cannot run code: a crafted zip whose pickled parts write a marker file is refused or loaded
without the marker ever appearing, through every entry point that loads a model."""

import base64
import io
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import pytest
import torch

from bench.cli import main
from envs.config import EnvConfig
from planners import make_planner
from planners.rl import paths, persistence
from planners.rl.paths import MODEL_DIR

SHIPPED = MODEL_DIR / "ppo_E1_3uav.zip"
TINY = ["--set", "n_copies=2", "--set", "n_steps=8"]


class _Payload:
    """Unpickling this writes the marker file (what an attacker's file would do, harmlessly)."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('pwned')",))


def _evil_copy(src: Path, dst: Path, marker: Path, where: str) -> Path:
    """``src`` with a payload in ``where``: ``data`` (SB3's cloudpickled values), ``weights`` (a pickle in
    policy.pth) or ``optimizer``."""
    blob = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            raw = zin.read(info)
            if info.filename == "data" and where == "data":
                data = json.loads(raw)
                for key in ("policy_class", "observation_space", "action_space", "lr_schedule", "_last_obs"):
                    data[key] = {":type:": "<class 'x'>", ":serialized:": blob}
                raw = json.dumps(data).encode()
            elif info.filename == "policy.pth" and where == "weights":
                buf = io.BytesIO()
                torch.save({"features": _Payload(marker)}, buf)
                raw = buf.getvalue()
            elif info.filename == "policy.optimizer.pth" and where == "optimizer":
                raw = pickle.dumps(_Payload(marker))
            zout.writestr(info, raw)
    return dst


@pytest.fixture
def small_model(tmp_path_factory):
    d = tmp_path_factory.mktemp("model")
    p = make_planner("ppo", EnvConfig(map="E1"), seed=0, n_copies=2, n_steps=8)
    p.fit(48)
    return p.save(d / "ppo.zip")


def test_the_payload_is_live_for_sb3s_own_loader(tmp_path, small_model):
    """The crafted file really runs code through SB3's ``load`` (so the tests below test something)."""
    from stable_baselines3 import PPO

    marker = tmp_path / "marker"
    evil = _evil_copy(SHIPPED, tmp_path / "evil.zip", marker, "data")
    with pytest.raises(Exception):  # noqa: B017 - whatever it raises afterwards, the code has run
        PPO.load(evil, device="cpu")
    assert marker.exists()


@pytest.mark.parametrize("where", ["data", "weights", "optimizer"])
def test_loading_a_crafted_model_never_runs_its_code(tmp_path, where):
    marker = tmp_path / "marker"
    evil = _evil_copy(SHIPPED, tmp_path / "ppo_E1_3uav.zip", marker, where)
    p = make_planner("ppo", EnvConfig(map="E1"))
    if where == "data":
        p.load(evil)  # the pickled values are ignored: the weights and JSON record are all that is read
        assert p.num_timesteps == persistence.read_meta(SHIPPED)["num_timesteps"]
    else:
        with pytest.raises(ValueError, match="holds no plain weights"):
            p.load(evil)
    assert not marker.exists()


def _cli_entry_points(model: Path, out: Path) -> list[list[str]]:
    return [
        ["evaluate", "--planner", "ppo", "--model", str(model), "--episodes", "1"],
        ["render", "--planner", "ppo", "--model", str(model), "--out", str(out / "r.png")],
        ["bench", "rl", "latency", "--model", str(model), "--calls", "5", "--rounds", "1"],
    ]


@pytest.mark.parametrize("where", ["data", "optimizer"])
def test_every_cli_entry_point_is_safe(tmp_path, capsys, where, monkeypatch):
    marker = tmp_path / "marker"
    evil = _evil_copy(SHIPPED, tmp_path / "evil.zip", marker, where)
    for argv in _cli_entry_points(evil, tmp_path):
        code = main(argv)
        assert code in (0, 2), argv
        if code == 2:
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and err[0].startswith("uavbench: error:"), err
    # the shipped model loaded by default, when a crafted file is dropped into results/models/
    models = tmp_path / "models"
    models.mkdir()
    shutil.copy(evil, models / "ppo_E1_3uav.zip")
    monkeypatch.setattr(paths, "MODEL_DIR", models)
    assert main(["evaluate", "--planner", "ppo", "--episodes", "1"]) in (0, 2)
    assert not marker.exists()


def test_train_resume_on_a_crafted_checkpoint_is_safe(tmp_path, small_model):
    marker = tmp_path / "marker"
    out = tmp_path / "run"
    out.mkdir()
    _evil_copy(small_model, out / "checkpoint.zip", marker, "data")
    argv = ["train", "--planner", "ppo", "--map", "E1", "--no-progress", "--threads", "1", *TINY,
            "--timesteps", "96", "--out", str(out), "--resume"]
    assert main(argv) == 0  # resumed from the weights; the pickled values were never read
    assert not marker.exists()
    _evil_copy(small_model, out / "checkpoint.zip", marker, "optimizer")
    assert main(argv) == 2 and not marker.exists()


def test_the_runner_model_cache_is_safe(tmp_path, small_model):
    from bench.run.models import try_load as _try_load

    marker = tmp_path / "marker"
    evil = _evil_copy(small_model, tmp_path / "cached.zip", marker, "weights")
    (tmp_path / "cached.json").write_text(json.dumps({"file": str(evil), "fit_s": 1.0}))
    assert _try_load(make_planner("ppo", EnvConfig(map="E1")), tmp_path / "cached.zip") is None  # retrains
    assert not marker.exists()


def _rezip(src: Path, dst: Path, change: dict) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename in change:
                if change[info.filename] is not None:
                    zout.writestr(info.filename, change[info.filename])
            else:
                zout.writestr(info, zin.read(info))
    return dst


def _bad_files(tmp: Path, good: Path) -> dict[str, Path]:
    meta = json.loads(zipfile.ZipFile(good).read(persistence.META_NAME))
    other = make_planner("ppo", EnvConfig(map="E1"), n_copies=2, n_steps=8, features_dim=32)
    other.fit(48)
    wrong = other.save(tmp / "wrong_shape_src.zip")
    truncated = tmp / "truncated.zip"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    (tmp / "not_a_zip.zip").write_text("hello")
    (tmp / "a_dir.zip").mkdir()
    return {
        "truncated": truncated,
        "not a zip": tmp / "not_a_zip.zip",
        "a directory": tmp / "a_dir.zip",
        "missing file": tmp / "nope.zip",
        "meta is a list": _rezip(good, tmp / "list.zip", {persistence.META_NAME: "[1, 2]"}),
        "meta is not JSON": _rezip(good, tmp / "nojson.zip", {persistence.META_NAME: "{oops"}),
        "no meta": _rezip(good, tmp / "nometa.zip", {persistence.META_NAME: None}),
        "no weights": _rezip(good, tmp / "noweights.zip", {"policy.pth": None}),
        "missing key": _rezip(good, tmp / "nokey.zip", {persistence.META_NAME: json.dumps(
            {k: v for k, v in meta.items() if k != "params"})}),
        "unknown setting": _rezip(good, tmp / "unknown.zip", {persistence.META_NAME: json.dumps(
            {**meta, "params": {**meta["params"], "evil": 1}})}),
        "setting of the wrong type": _rezip(good, tmp / "wrongtype.zip", {persistence.META_NAME: json.dumps(
            {**meta, "params": {**meta["params"], "n_steps": "many"}})}),
        "NaN in the record": _rezip(good, tmp / "nan.zip", {persistence.META_NAME: json.dumps(
            {**meta, "params": {**meta["params"], "learning_rate": float("nan")}})}),
        "config not a task": _rezip(good, tmp / "badcfg.zip", {persistence.META_NAME: json.dumps(
            {**meta, "config": {**meta["config"], "actions": 7}})}),
        "weights of another shape": _rezip(good, tmp / "shape.zip", {
            "policy.pth": zipfile.ZipFile(wrong).read("policy.pth"),
            "policy.optimizer.pth": zipfile.ZipFile(wrong).read("policy.optimizer.pth")}),
    }


def test_a_model_file_that_is_not_ours_is_one_line_and_exit_2(tmp_path, capsys, small_model):
    for what, path in _bad_files(tmp_path, small_model).items():
        code = main(["evaluate", "--planner", "ppo", "--model", str(path), "--episodes", "1"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2, what
        assert len(err) == 1 and err[0].startswith("uavbench: error:") and str(path) in err[0], (what, err)


def test_saved_and_converted_models_hold_no_pickles(tmp_path, small_model, capsys):
    assert not persistence.holds_pickles(small_model)
    data = json.loads(zipfile.ZipFile(small_model).read("data"))
    assert not any(isinstance(v, dict) and ":serialized:" in v for v in data.values())
    # an old-format file (SB3's own save, pickles included) converts, and flies as before
    p = make_planner("ppo", EnvConfig(map="E1"), seed=0, n_copies=2, n_steps=8)
    p.fit(48)
    old = tmp_path / "old.zip"
    p.model.save(old)
    with zipfile.ZipFile(old, "a") as zf:
        zf.writestr(persistence.META_NAME, zipfile.ZipFile(small_model).read(persistence.META_NAME))
    assert persistence.holds_pickles(old)
    assert main(["models", "convert", str(old), "--out", str(tmp_path / "new.zip")]) == 0
    assert not persistence.holds_pickles(tmp_path / "new.zip")
    a = make_planner("ppo", EnvConfig(map="E1")).load(old).model.policy.state_dict()
    b = make_planner("ppo", EnvConfig(map="E1")).load(tmp_path / "new.zip").model.policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert main(["models", "inspect", str(tmp_path / "new.zip")]) == 0
    assert "pickled values: no" in capsys.readouterr().out


def test_shipped_models_are_pickle_free():
    for path in sorted(MODEL_DIR.rglob("*.zip")):
        assert not persistence.holds_pickles(path), path


def test_a_loaded_model_is_the_saved_one(tmp_path):
    """Rebuilt from settings + weights: the same parameters, optimizer state, counters and actions."""
    from envs.sim import CoverageSim

    p = make_planner("ppo", EnvConfig(map="E1"), seed=3, n_copies=2, n_steps=8, deterministic=True)
    p.fit(48)
    q = make_planner("ppo", EnvConfig(map="E1")).load(p.save(tmp_path / "m.zip"))
    a, b = p.model.policy.state_dict(), q.model.policy.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    sa, sb = p.model.policy.optimizer.state_dict()["state"], q.model.policy.optimizer.state_dict()["state"]
    assert all(torch.equal(sa[i]["exp_avg"], sb[i]["exp_avg"]) for i in sa)
    assert (q.num_timesteps, q.model._n_updates) == (p.num_timesteps, p.model._n_updates)
    sim = CoverageSim(q.config, 4, seed=0)
    sim.reset()
    assert (p.act(sim)[0] == q.act(sim)[0]).all()
