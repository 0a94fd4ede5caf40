"""ELAST on an env elast has never heard of: LeRobot's PushT (gym-pusht).

Collect the paper's random-action data from the Gymnasium env at 64x64,
train ELAST's models, and evaluate the agent towards goal frames that show
the T at its target pose. Quick preset by default (a few minutes on 2
cores); pass --full for the paper's training preset.

    target/pyenv/bin/python crates/python/examples/pusht.py [--episodes 200] [--full]
"""

import argparse
import pathlib

import gymnasium as gym
import gym_pusht  # noqa: F401  (registers gym_pusht/PushT-v0)

import elast

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--episodes", type=int, default=200)
p.add_argument("--out", default="out/pusht")
p.add_argument("--full", action="store_true")
args = p.parse_args()

kw = dict(obs_type="pixels", observation_width=64, observation_height=64)
env = gym.make("gym_pusht/PushT-v0", **kw)
out = pathlib.Path(args.out)
out.mkdir(parents=True, exist_ok=True)
data = out / "data.npz"
n = elast.collect(env, episodes=args.episodes, episode_len=25, seed=0, path=data)
print(f"collected {n} frames into {data}")
elast.train(data, out, quick=not args.full, seed=0)
agent = elast.Agent.load(out, method="elast")

goal_env = gym.make("gym_pusht/PushT-v0", **kw)


def goal_fn(env, obs, info):
    """The goal frame: the T at its target pose, the pusher where it is."""
    frame, _ = goal_env.reset(options={"reset_to_state": [*info["pos_agent"], *info["goal_pose"]]})
    return frame


r = elast.evaluate(agent, env, episodes=10, seed=1, goal_fn=goal_fn, success_key="is_success", max_steps=100)
print(f"ELAST on PushT: {sum(r.success)} of {r.episodes} episodes reach the goal coverage")
plan = agent.last_plan()
print("last plan:", None if plan is None else f"{plan.shape[0]} latent nodes of width {plan.shape[1]}")
