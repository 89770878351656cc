"""ONNX policies: the shipped learners exported act as their SB3 planners; the contract is checked before any step."""

import pickle

import numpy as np
import pytest

pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

import torch  # noqa: E402
import torch.nn as nn  # noqa: E402

from bench.cli import main  # noqa: E402
from bench.evaluate import evaluate  # noqa: E402
from envs import EnvConfig  # noqa: E402
from planners import make_planner  # noqa: E402
from planners.onnx_policy import META_PREFIX, SHIPPED_ONNX  # noqa: E402
from planners.rl.paths import MODEL_DIR  # noqa: E402

LEARNERS = ["ppo", "a2c", "pg", "recurrent_ppo"]


def _recorded(planner):
    """The planner, its joint actions recorded as evaluate() asks for them."""
    planner.recorded = []
    inner = planner._act

    def act(sim, state):
        actions, state = inner(sim, state)
        planner.recorded.append(actions.copy())
        return actions, state

    planner._act = act
    return planner


def _same_flights(sb3, onnx_planner, episodes=2):
    a, b = _recorded(sb3), _recorded(onnx_planner)
    ra, rb = evaluate(a, episodes=episodes, seed=0), evaluate(b, episodes=episodes, seed=0)
    assert len(a.recorded) == len(b.recorded)
    assert all(np.array_equal(x, y) for x, y in zip(a.recorded, b.recorded, strict=True))
    assert [m.to_dict() for m in ra.episodes] == [m.to_dict() for m in rb.episodes]
    return rb


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("onnx")
    out = {}
    for name in LEARNERS:
        out[name] = d / f"{name}.onnx"
        assert main(["models", "export-onnx", str(MODEL_DIR / f"{name}_E1_3uav.zip"), "--out", str(out[name])]) == 0
    return out


@pytest.mark.parametrize("name", LEARNERS)
def test_an_exported_shipped_learner_acts_as_its_sb3_planner(name, exported):
    """Same joint actions at every step on E1-E3, with and without the joint-move rule; the model's recorded
    acting settings (sampling from the planner's generator) are the SB3 planner's; decision time as SB3's."""
    for map_name in ("E1", "E2", "E3"):
        for shield in (False, True):
            cfg = EnvConfig(map=map_name, n_uavs=3)
            sb3 = make_planner(name, cfg, seed=1, shield=shield).load_default()
            onnx_p = make_planner("onnx", cfg, seed=1, model=str(exported[name]), shield=shield)
            res = _same_flights(sb3, onnx_p)
            assert res.decision_ms > 0 and res.warmup_ms > 0
            s = res.summary()
            assert s["model_source"] == name and s["model_form"] == "decentralized" and s["deterministic"] is False
    assert (exported[name].stat().st_size > 0) and not list(exported[name].parent.glob(".*tmp"))


def test_the_shipped_onnx_policy_is_the_shipped_ppo_model(exported):
    import onnx

    shipped = {p.key: p.value for p in onnx.load(str(SHIPPED_ONNX)).metadata_props}
    fresh = {p.key: p.value for p in onnx.load(str(exported["ppo"])).metadata_props}
    import json

    trained = json.loads((MODEL_DIR / "ppo_E1_3uav.validation.json").read_text())["best"]["timesteps"]
    assert shipped == fresh and shipped[META_PREFIX + "agent_steps"] == str(trained)
    cfg = EnvConfig(map="E3", n_uavs=3)
    _same_flights(make_planner("ppo", cfg, seed=0, deterministic=True).load_default(),
                  make_planner("onnx", cfg, seed=0, deterministic=True))  # given settings win over the model's


def _export(module, inputs, path, names=("obs",), outs=("logits",), meta=None):
    torch.onnx.export(module, inputs, str(path), input_names=list(names), output_names=list(outs),
                      dynamic_axes={k: {0: "n"} for k in (*names, *outs)}, opset_version=17, dynamo=False)
    if meta:
        import onnx

        proto = onnx.load(str(path))
        for k, v in meta.items():
            proto.metadata_props.add(key=META_PREFIX + k, value=v)
        onnx.save(proto, str(path))
    return path


class _Centralized(nn.Module):
    """(B, U, 4, 15, 15) -> (B, U, 4): a toy score per move (uncovered neighbours first)."""

    def forward(self, obs):
        c = obs[:, :, 3]
        return torch.stack([-c[:, :, 6, 7], -c[:, :, 7, 8], -c[:, :, 8, 7], -c[:, :, 7, 6]], -1)


def test_contract_mismatches_are_one_line_exit_2(tmp_path, capsys):
    full = _export(nn.Sequential(nn.Flatten(), nn.Linear(4 * 12 * 12, 4)), torch.zeros(2, 4, 12, 12),
                   tmp_path / "full.onnx", meta={"view": "full"})
    bare = _export(nn.Sequential(nn.Flatten(), nn.Linear(4 * 12 * 12, 4)), torch.zeros(2, 4, 12, 12),
                   tmp_path / "bare.onnx")  # no metadata: the view is read from the shape
    cent = _export(_Centralized(), torch.zeros(1, 3, 4, 15, 15), tmp_path / "cent.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    cases = [
        ([f"model={SHIPPED_ONNX}"], ["--actions", "5"], "scores 4 actions, the task has 5"),
        ([f"model={full}"], ["--map", "maze:15:15:3"], "reads 12x12 full-map images, the task's map is 15x15"),
        ([f"model={bare}"], ["--map", "maze:15:15:3"], "neither the map's 15x15 (full view) nor an ego window"),
        ([f"model={cent}"], ["--uavs", "4"], "acts for 3 UAVs, the task has 4"),
        ([f"model={tmp_path / 'junk.onnx'}"], [], "not a readable ONNX model"),
        ([f"model={tmp_path / 'none.onnx'}"], [], "no such ONNX model"),
    ]
    for sets, task, why in cases:
        capsys.readouterr()
        rc = main(["evaluate", "--planner", "onnx", "--episodes", "1", *task, *[f"--set={s}" for s in sets]])
        err = capsys.readouterr().err
        assert rc == 2 and why in err and len(err.strip().splitlines()) == 1, (why, err)
    # the matching tasks run: a full-view policy with no metadata, the centralized form with 3 UAVs
    assert evaluate(make_planner("onnx", EnvConfig(map="E2"), model=str(bare)), episodes=1).episodes[0].steps > 0
    res = evaluate(make_planner("onnx", EnvConfig(map="E1"), model=str(cent)), episodes=1)
    assert res.episodes[0].coverage > 0 and res.summary()["model_form"] == "centralized"


def test_a_decentralized_sb3_model_exports_in_the_centralized_form(tmp_path):
    """SB3's one-actor-per-UAV mode (untrained weights suffice) as one ONNX call for all UAVs."""
    cfg = EnvConfig(map="E1", n_uavs=3)
    sb3 = make_planner("ppo", cfg, mode="decentralized", view="ego", frontier=True, n_steps=8, batch_size=24)
    sb3.build()
    sb3.save(tmp_path / "dec.zip")
    assert main(["models", "export-onnx", str(tmp_path / "dec.zip"), "--out", str(tmp_path / "dec.onnx")]) == 0
    p = make_planner("onnx", cfg, model=str(tmp_path / "dec.onnx"))
    assert p.contract.form == "centralized" and p.contract.n_uavs == 3
    _same_flights(make_planner("ppo", cfg).load(tmp_path / "dec.zip"), p, episodes=1)


def test_the_onnx_planner_pickles_and_transfers():
    p = make_planner("onnx", EnvConfig(map="E1"), seed=2)
    q = pickle.loads(pickle.dumps(p))
    assert q._sess is None and q.acting == p.acting
    assert evaluate(q, episodes=1).episodes[0].to_dict() == evaluate(p, episodes=1).episodes[0].to_dict()
    t = p.transfer(EnvConfig(map="E3", n_uavs=5))
    assert t.acting == p.acting and evaluate(t, episodes=1).episodes[0].coverage > 0.5


def test_the_cleanrl_example_trains_exports_and_evaluates(tmp_path, capsys):
    """examples/cleanrl_ppo_onnx.py end to end on a tiny budget: its ONNX file passes the contract."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "policy.onnx"
    subprocess.run([sys.executable, str(root / "examples" / "cleanrl_ppo_onnx.py"), "--timesteps", "96", "--envs", "2",
                    "--steps", "16", "--out", str(out)], check=True, capture_output=True, timeout=300)
    assert main(["evaluate", "--planner", "onnx", "--set", f"model={out}", "--set", "shield=true", "--map", "E3",
                 "--episodes", "1", "--json"]) == 0
    assert '"model_source": "examples/cleanrl_ppo_onnx.py"' in capsys.readouterr().out


def test_the_committed_cleanrl_policy_covers_e1_to_e3_through_the_joint_move_rule():
    """docs/policies.md's figures: full coverage, no collision, on the training map and the two others."""
    for map_name in ("E1", "E2", "E3"):
        p = make_planner("onnx", EnvConfig(map=map_name), model=str(MODEL_DIR / "cleanrl_ppo_E1_3uav.onnx"),
                         shield=True)
        m = evaluate(p, episodes=2).episodes
        assert all(e.full_coverage and e.collisions_uav == 0 and e.collisions_obstacle == 0 for e in m)


def test_model_option_names_the_onnx_file(capsys):
    model = str(MODEL_DIR / "cleanrl_ppo_E1_3uav.onnx")
    assert main(["evaluate", "--planner", "onnx", "--model", model, "--episodes", "1", "--json"]) == 0
    assert f'"model": "{model}"' in capsys.readouterr().out
    assert main(["evaluate", "--planner", "onnx", "--model", model, "--set", f"model={model}"]) == 2
    assert "name the model twice" in capsys.readouterr().err


def test_a_replaced_policy_file_is_another_run(tmp_path):
    import shutil

    from bench.experiment.model import Cell

    path = tmp_path / "p.onnx"
    shutil.copy(MODEL_DIR / "cleanrl_ppo_E1_3uav.onnx", path)

    def cell():
        return Cell("onnx", None, "E1", 3, 4, "shaped", 0, None, 2, settings={"model": str(path)})

    before = cell().config_hash
    assert cell().config_hash == before
    shutil.copy(SHIPPED_ONNX, path)
    assert cell().config_hash != before
    assert Cell("onnx", None, "E1", 3, 4, "shaped", 0, None, 2).key()["model_sha"] is not None  # the default


def test_an_onnx_row_in_tables_3_and_4(tmp_path):
    """A policy file trained elsewhere: Table 4 shows its decision time and no training time; Table 3 says it
    was given as a file, not planned per map."""
    exp = tmp_path / "pol.toml"
    exp.write_text('name = "pol"\ntrain_maps = ["E1"]\ntest_maps = ["E1", "E2"]\nseeds = [0]\nepisodes = 1\n'
                   '[planners.onnx]\nsettings = { shield = true }\n')
    out = tmp_path / "out"
    assert main(["run", str(exp), "--out", str(out), "--jobs", "1"]) in (0, None)
    assert main(["report", str(exp), "--out", str(out)]) in (0, None)
    row = next(line for line in (out / "tables" / "table4.md").read_text().splitlines()
               if line.startswith("| ONNX policy"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[2].split()[0]) > 0 and cells[4] == "—"  # decision time measured, no training here
    assert "— (policy file)" in (out / "tables" / "table3.md").read_text()
