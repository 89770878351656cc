"""``uavbench bench env --peers``: this side's steppers, the runners' line protocol, the one-line refusal
without the peers' venvs (the peers themselves are not installed in CI: ``make peers``)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from bench.cli import main
from bench.speed.peer_table import HERE, batched_stepper, pz_stepper, sim_ego_stepper


def test_without_a_peer_venv_one_line_and_exit_2(tmp_path, capsys):
    assert main(["bench", "env", "--peers", "--peers-dir", str(tmp_path), "--seconds", "0.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and ".venv-peers-jumanji" in err and "make peers" in err
    (tmp_path / ".venv-peers-jumanji" / "bin").mkdir(parents=True)
    (tmp_path / ".venv-peers-jumanji" / "bin" / "python").write_text("")
    assert main(["bench", "env", "--peers", "--peers-dir", str(tmp_path)]) == 2  # the second one checked too
    assert ".venv-peers-pogema" in capsys.readouterr().err


@pytest.mark.parametrize("make", [lambda: batched_stepper("maze:10:10:0", 4, 3, "full"),
                                  lambda: batched_stepper("maze:10:10:0", 2, 8, "ego"),
                                  lambda: sim_ego_stepper("random:10:10:0", 3, 3),
                                  lambda: pz_stepper("random:10:10:0", 2, 3)])
def test_our_steppers_run_through_episode_ends(make):
    step, n = make()
    for _ in range(400):  # past i_max: the ended episodes reset
        step()
    assert n > 0


def test_the_runner_protocol(tmp_path):
    # the shared loop with a stepper of its own, under this interpreter: rates, a refused cell, quit
    script = tmp_path / "run_fake.py"
    script.write_text("import sys\nsys.path.insert(0, sys.argv[1])\nfrom _protocol import serve\n"
                      "def build(cell):\n    if cell['n'] < 1:\n        raise ValueError('n must be >= 1')\n"
                      "    return (lambda: None), cell['n']\nserve(build, {'fake': '1'})\n")
    reqs = [{"cell": {"n": 3}, "seconds": 0.01}, {"cell": {"n": 0}, "seconds": 0.01}, {"quit": True}]
    out = subprocess.run([sys.executable, str(script), str(HERE)], input="\n".join(map(json.dumps, reqs)) + "\n",
                         capture_output=True, text=True, timeout=60, check=True).stdout.splitlines()
    answers = [json.loads(line) for line in out]
    assert answers[0] == {"versions": {"fake": "1"}} and answers[1]["rate"] > 0
    assert answers[2] == {"error": "ValueError: n must be >= 1"} and len(answers) == 3
