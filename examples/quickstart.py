"""Quickstart: Caresser-v0 with Gymnasium, its exact model, and value iteration on it.

Run: python examples/quickstart.py
"""

import gymnasium as gym
import numpy as np

import caresser_gym  # noqa: F401  (registers Caresser-v0)
from caresser_gym.task.exercise import AssistanceLevel

env = gym.make("Caresser-v0", patient="default", render_mode="ansi")
obs, info = env.reset(seed=0)
print(env.render())

# A hand-written policy: escalate assistance with the attempt number.
done, total = False, 0.0
while not done:
    level = min(2 * (info["attempt"] - 1), 6)
    obs, reward, terminated, truncated, info = env.step(level)
    total += reward
    done = terminated or truncated
    print(
        f"{AssistanceLevel(level).name:<15} -> {info['patient_action']:<15} "
        f"tokens {info['tokens_placed']}, attempt {info['attempt']}"
    )
print(env.render())
print(f"return of the escalating policy: {total:.2f}")

# The exact tabular model: plan the optimal policy by backward induction over the horizon.
model = env.unwrapped
T, R, H = model.transition_matrix, model.reward_matrix, model.horizon
V = np.zeros(T.shape[0])
for _ in range(H):
    Q = R + T @ V
    V = Q.max(axis=1)
print(f"optimal expected return from the start: {V[0]:.2f} (S={T.shape[0]}, A={T.shape[1]}, H={H})")

# The native vector env steps 1,024 exercises at once.
vec = gym.make_vec("Caresser-v0", num_envs=1024)
obs, _ = vec.reset(seed=0)
obs, rewards, terminated, truncated, infos = vec.step(Q.argmax(axis=1)[obs])
print(f"vector env: {type(vec).__name__}, mean first-step reward {rewards.mean():.3f}")
