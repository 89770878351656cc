"""Generated maps by reference (``maze:H:W:SEED``), wherever a map is taken."""

import numpy as np
import pytest

from bench.cli import main
from envs.maps import MapError, load_map, maze_map, random_map


def test_a_reference_is_the_generator_map():
    assert np.array_equal(load_map("maze:16:12:3").obstacle, maze_map(16, 12, 3).obstacle)
    assert np.array_equal(load_map("random:9:9:1").nfz, random_map(9, 9, 1).nfz)
    assert load_map("maze:16:12:3").name == "maze16x12_s3"


@pytest.mark.parametrize("ref", ["maze:16:x:3", "random:16:16", "maze:2:16:1", "maze:16:16:-1", "random:999:9:1"])
def test_a_bad_reference_is_one_line(ref, capsys):
    with pytest.raises(MapError):
        load_map(ref)
    assert main(["evaluate", "--planner", "greedy", "--map", ref, "--episodes", "1"]) == 2
    assert capsys.readouterr().err.count("\n") == 1
