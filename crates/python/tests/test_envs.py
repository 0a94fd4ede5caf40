"""elast's worlds as Gymnasium envs: the API contract, and behaviour that
matters (the oracle, acting through the Python face, solves the episodes)."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import elast


@pytest.mark.parametrize("env_id", sorted(elast.ENV_IDS))
def test_check_env_passes(env_id):
    env = gym.make(env_id, render_mode="rgb_array").unwrapped
    check_env(env)
    obs, info = env.reset(seed=3)
    assert obs.shape == (64, 64, 3) and obs.dtype == np.uint8
    assert info["goal"].shape == (64, 64, 3)
    assert info["success"] is False
    # The goal frame differs from the start frame: a real task.
    assert np.abs(info["goal"].astype(int) - obs.astype(int)).sum() > 0


def test_reset_seed_draws_the_same_case_and_truncates_at_max_steps():
    env = gym.make("elast/BlockS-v0")
    a, ia = env.reset(seed=7)
    b, ib = env.reset(seed=7)
    assert np.array_equal(a, b) and np.array_equal(ia["goal"], ib["goal"])
    c, _ = env.reset(seed=8)
    assert not np.array_equal(a, c)
    env.reset(seed=7)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
        steps += 1
        assert not terminated
    assert steps == env.unwrapped.max_steps == 100


@pytest.mark.parametrize("env_id", ["elast/BlockS-v0", "elast/PlanarRobot-v0"])
def test_the_oracle_agent_solves_episodes_through_the_python_face(env_id):
    env = gym.make(env_id)
    agent = elast.Agent.load(method="oracle", env=elast.ENV_IDS[env_id])
    r = elast.evaluate(agent, env, episodes=3, seed=1)
    assert r.episodes == 3
    assert r.success_rate == 1.0, r
    assert all(s <= env.unwrapped.max_steps for s in r.steps)


def test_random_actions_rarely_solve_block_s_hard():
    env = gym.make("elast/BlockS-v0", level="hard")
    agent = elast.Agent.load(method="random", env="block-s")
    r = elast.evaluate(agent, env.unwrapped, episodes=3, seed=0)
    assert r.success_rate < 1.0


def test_a_custom_layout_is_its_own_world(tmp_path):
    layout = tmp_path / "room.toml"
    layout.write_text(
        'name = "room"\nmax_steps = 60\nlatent_dim = 8\n'
        "[[walls]]\nmin = [-0.05, -1.0]\nmax = [0.05, 0.6]\n"
    )
    env = elast.ElastEnv(layout=str(layout))
    assert env.sim.name == "room" and env.sim.key.startswith("room-layout-")
    check_env(env)
    _, info = env.reset(seed=0)
    assert info["witness_steps"] * 4 >= 60
    # Its data is recorded under its own key, never a built-in id.
    n = elast.collect(env, 2, 5, 0, tmp_path / "room.npz")
    meta = elast.read_dataset_meta(tmp_path / "room.npz")
    assert n >= 4 and f'"gym:elast/{env.sim.key}"' in meta
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "../x"\nmax_steps = 60\nlatent_dim = 8\n')
    with pytest.raises(elast.ElastError, match="name"):
        elast.ElastEnv(layout=str(bad))


def test_context_envs_are_refused_by_the_python_collector(tmp_path):
    with pytest.raises(ValueError, match="context env"):
        elast.collect(gym.make("elast/BlockParam-v0"), 1, 3, 0, tmp_path / "p.npz")


def test_bad_input_is_a_clear_error():
    with pytest.raises(elast.ElastError, match="block-x"):
        elast.ElastEnv(env="block-x")
    with pytest.raises(elast.ElastError, match="extreme"):
        elast.ElastEnv(env="block-s", level="extreme")
    sim = elast.SimEnv("block-s")
    with pytest.raises(elast.ElastError, match="reset"):
        sim.step(np.zeros(2, np.float32))
    sim.reset(0)
    with pytest.raises(elast.ElastError, match="takes 2"):
        sim.step(np.zeros(3, np.float32))
    with pytest.raises(elast.ElastError, match="needs run_dir"):
        elast.Agent.load(method="elast")
    with pytest.raises(elast.ElastError, match="unknown method"):
        elast.Agent.load(method="nonsense", env="block-s")


def test_episode_actions_are_the_papers_process():
    a = elast.episode_actions(0, 0, 2, 500)
    b = elast.episode_actions(0, 0, 2, 500)
    assert a.shape == (500, 2) and np.array_equal(a, b)
    assert a.min() >= -1.0 and a.max() <= 1.0
    # A smooth random walk: consecutive actions differ far less than
    # independent uniform draws would (E|u - v| = 2/3).
    assert np.abs(np.diff(a, axis=0)).mean() < 0.3
    assert not np.array_equal(a, elast.episode_actions(0, 1, 2, 500))
