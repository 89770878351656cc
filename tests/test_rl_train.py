"""``uavbench train``: kill a training subprocess, resume it, the timestep counter continues."""

import json
import subprocess
import sys
import time
from pathlib import Path

from bench.cli import main
from planners.rl.sb3_planners import read_meta

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["train", "--planner", "a2c", "--map", "E1", "--uavs", "3", "--no-progress", "--threads", "1",
        "--set", "n_copies=2", "--set", "n_steps=8", "--checkpoint-every", "1"]


def test_kill_and_resume_continues_the_counter(tmp_path):
    out = tmp_path / "run"
    ckpt = out / "checkpoint.zip"
    proc = subprocess.Popen([sys.executable, "-m", "bench", *ARGS, "--timesteps", "100000000", "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 150
        while time.time() < deadline and not ckpt.exists():
            assert proc.poll() is None, proc.stderr.read().decode()[-500:]
            time.sleep(0.2)
        assert ckpt.exists(), "no checkpoint written"
        time.sleep(1.0)  # let it write a few more, then kill it without warning (possibly mid-write)
    finally:
        proc.kill()
        proc.wait()
    n0 = read_meta(ckpt)["num_timesteps"]  # the last complete checkpoint is intact
    assert n0 > 0
    target = n0 + 100
    assert main([*ARGS, "--timesteps", str(target), "--out", str(out), "--resume"]) == 0
    record = json.loads((out / "train.json").read_text())
    assert record["start_timesteps"] == n0 and record["num_timesteps"] >= target
    assert read_meta(out / "model.zip")["num_timesteps"] == record["num_timesteps"]
    # without --resume an existing checkpoint is not overwritten
    assert main([*ARGS, "--timesteps", str(target), "--out", str(out)]) == 2


def test_train_refuses_a_checkpoint_of_another_task(tmp_path):
    out = tmp_path / "run"
    assert main([*ARGS, "--timesteps", "48", "--out", str(out)]) == 0
    assert main([*ARGS[:4], "E2", *ARGS[5:], "--timesteps", "96", "--out", str(out), "--resume"]) == 2


def test_resume_may_change_the_training_maps(tmp_path):
    """A resumed leg keeps the checkpoint's settings, except the training maps and start rule that a
    ``--set`` changes (fine-tuning on new maps); the counter continues."""
    out = tmp_path / "run"
    assert main([*ARGS, "--timesteps", "48", "--out", str(out)]) == 0
    assert main([*ARGS, "--timesteps", "96", "--out", str(out), "--resume",
                 "--set", 'train_maps=["maze:12:12:1"]', "--set", "learning_rate=0.5"]) == 0
    meta = read_meta(out / "model.zip")
    assert meta["params"]["train_maps"] == ["maze:12:12:1"] and meta["num_timesteps"] >= 96
    assert meta["params"]["learning_rate"] != 0.5  # not a resume override: the checkpoint's value stays


def test_a_bad_training_map_is_one_line_and_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*ARGS, "--timesteps", "48", "--out", str(out), "--set", 'train_maps=["maze:12:x:1"]']) == 2
    assert "expected maze:H:W:SEED" in capsys.readouterr().err and not out.exists()
