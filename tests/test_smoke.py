from envs import EnvConfig
from bench.evaluate import evaluate
from planners import make_planner


def test_greedy_covers_e1():
    res = evaluate(make_planner("greedy", EnvConfig(map="E1")), episodes=1).summary()
    assert res["coverage"] == 1.0
