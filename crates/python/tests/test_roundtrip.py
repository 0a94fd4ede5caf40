"""The full loop from Python: collect a dataset from a Gymnasium env, train
ELAST (quick preset), load the agent and act; on elast's block-s and on a
third-party env elast has never heard of (gym-pusht's PushT)."""

import json

import gymnasium as gym
import numpy as np
import pytest

import elast


def _check_trained(run_dir):
    metrics = json.loads((run_dir / "model" / "metrics.json").read_text())
    m = metrics["final_metrics"]
    # The encoder learned something: InfoNCE top-1 well above chance.
    assert m["val_infonce_top1"] > 3 * m["chance_top1"], m
    return metrics


def test_collect_train_act_on_block_s(tmp_path):
    env = gym.make("elast/BlockS-v0")
    path = tmp_path / "block-s.npz"
    n = elast.collect(env, episodes=60, episode_len=25, seed=0, path=path)
    # An episode ends early where the random walk happens onto its goal.
    assert 50 * 25 < n <= 60 * 25
    meta = json.loads(elast.read_dataset_meta(path))
    assert meta["env"] == "gym:elast/block-s-medium"  # the world and the suite its starts come from
    assert meta["size"]["episodes_per_context"] == 60
    assert meta["action_dim"] == 2 and meta["image_size"] == 64
    run = tmp_path / "run"
    elast.train(path, run, quick=True, seed=0, threads=2, verbose=False)
    _check_trained(run)
    agent = elast.Agent.load(run, method="elast")
    assert agent.env == "gym:elast/block-s-medium" and agent.action_dim == 2
    obs, info = env.reset(seed=5)
    agent.reset(info["goal"], max_steps=100)
    a = agent.act(obs)
    assert a.shape == (2,) and np.all(np.abs(a) <= 1.0)
    plan = agent.last_plan()
    assert plan is not None and plan.ndim == 2 and plan.shape[0] >= 1
    assert agent.last_latent().shape == (plan.shape[1],)
    # Ten steps an episode: the loop, not the quick model's success, is
    # under test, and the dev build plans a step in about 0.4 s.
    r = elast.evaluate(agent, env.unwrapped, episodes=2, seed=0, max_steps=10)
    assert r.episodes == 2 and all(0 < s <= 10 for s in r.steps) and len(r.planning_seconds) > 0


def test_collect_train_act_on_a_third_party_env(tmp_path):
    gym_pusht = pytest.importorskip("gym_pusht")
    assert gym_pusht is not None
    kw = dict(obs_type="pixels", observation_width=64, observation_height=64)
    env = gym.make("gym_pusht/PushT-v0", **kw)
    path = tmp_path / "pusht.npz"
    n = elast.collect(env, episodes=40, episode_len=20, seed=0, path=path)
    assert n == 40 * 20
    meta = json.loads(elast.read_dataset_meta(path))
    assert meta["env"] == "gym:gym_pusht/PushT-v0" and meta["action_dim"] == 2
    run = tmp_path / "run"
    elast.train(path, run, quick=True, seed=0, threads=2, verbose=False)
    _check_trained(run)
    agent = elast.Agent.load(run, method="elast")

    goal_env = gym.make("gym_pusht/PushT-v0", **kw)

    def goal_fn(env, obs, info):
        # The T at its goal pose, the agent where it starts.
        goal = [*info["pos_agent"], *info["goal_pose"]]
        frame, _ = goal_env.reset(options={"reset_to_state": goal})
        return frame

    r = elast.evaluate(agent, env, episodes=2, seed=0, goal_fn=goal_fn, success_key="is_success", max_steps=20)
    assert r.episodes == 2 and all(0 < s <= 20 for s in r.steps)


def test_bad_datasets_are_refused(tmp_path):
    frames = np.zeros((4, 64, 64, 3), np.uint8)
    with pytest.raises(elast.ElastError, match=r"\[-1, 1\]"):
        elast.write_dataset(tmp_path / "a.npz", "x", frames, np.full((4, 2), 2.0, np.float32), [4], 0)
    with pytest.raises(elast.ElastError, match="sum to"):
        elast.write_dataset(tmp_path / "a.npz", "x", frames, np.zeros((4, 2), np.float32), [3], 0)
    with pytest.raises(elast.ElastError, match=".npz"):
        elast.write_dataset(tmp_path / "a.txt", "x", frames, np.zeros((4, 2), np.float32), [4], 0)
    assert not any(tmp_path.iterdir())
    env = gym.make("elast/BlockS-v0", resolution=48)
    with pytest.raises(ValueError, match="multiple of 16"):
        elast.collect(gym.make("elast/BlockS-v0", resolution=40), 1, 3, 0, tmp_path / "b.npz")
    assert env is not None
