"""Learn to hover with the cross-entropy method, numpy only, on the native vector env.

The policy is linear, with the structure of a cascaded hover controller: the thrust U1 sees the
height error and climb rate, the roll torque U2 the Y error, Y velocity, roll (R32) and roll
rate, the pitch torque U3 the same along X (R31, q), the yaw torque U4 the yaw (R21) and yaw
rate; quadfmu.control's inverse mixer turns the four controls into the normalised rotor
speeds (linearised at hover, a fixed 4 x 4 matrix). Twelve gains and a thrust trim are learnt.
Each generation samples a population of policies around the current mean, flies
every one on a handful of random starts (all of them together in one vector env: one C call per
control step for the whole population), and moves the mean to the best tenth. Training flies
the 1 N gust of examples/hover_lqr.py (0.5 s, sideways) in every episode.

At the end the mean policy flies the gust from hover at the target, and the script prints how
long training took and the largest distance from the target.

    python examples/learn_hover_cem.py
"""

from __future__ import annotations

import time

import gymnasium
import numpy as np

import quadfmu.gym  # noqa: F401  (registers QuadHover-v0)
from quadfmu.control import rpm_from_controls, vehicle

GUST = ((1.0, 0.0, 0.0), 1.0, 0.5)  # F_E [N], from 1 s for 0.5 s: examples/hover_lqr.py's
OBS = 18
ACTION_SCALE = 0.25  # QuadHover-v0's default: a = 1 is 25 % above the hover speed
# Which observations each control sees (indices into the observation: e_p 0-2, xi_dot 3-5,
# R row-major 6-14, omega_B 15-17), and the size of one unit of that control.
STRUCTURE = {
    "U1": ([2, 5], 1.0),              # e_Z, Zdot; 1 N
    "U2": ([1, 4, 6 + 7, 15], 1.0),   # e_Y, Ydot, R32 = sin(phi) cos(theta), p; 1 N m
    "U3": ([0, 3, 6 + 6, 16], 1.0),   # e_X, Xdot, R31 = -sin(theta), q; 1 N m
    "U4": ([6 + 3, 17], 1.0),         # R21 = sin(psi) cos(theta), r; 1 N m
}
N_PARAMS = sum(len(index) for index, _ in STRUCTURE.values()) + 1  # + the thrust trim


def mixer() -> np.ndarray:
    """(4, 4): normalised rotor speeds per unit of each control, quadfmu.control's inverse
    mixer linearised at hover by central differences."""
    P = vehicle("paper")
    hover = np.array([P.m * P.g, 0.0, 0.0, 0.0])
    n_hover = float(rpm_from_controls(hover)[0])
    columns = []
    for j, (_, unit) in enumerate(STRUCTURE.values()):
        dU = np.zeros(4)
        dU[j] = 1e-3 * unit
        dn = rpm_from_controls(hover + dU) - rpm_from_controls(hover - dU)
        columns.append(dn / (2e-3) / n_hover / ACTION_SCALE)
    return np.column_stack(columns)


MIXER = mixer()


def gains(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P, 4, OBS) gain matrices in control units and (P, 4) trims from parameter vectors."""
    K = np.zeros((theta.shape[0], 4, OBS))
    at = 0
    for j, (index, _) in enumerate(STRUCTURE.values()):
        K[:, j, index] = theta[:, at:at + len(index)]
        at += len(index)
    trim = np.zeros((theta.shape[0], 4))
    trim[:, 0] = theta[:, at]
    return K, trim


def policy_actions(theta: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Actions of P policies on their M vehicles each: theta (P, N_PARAMS), obs (P, M, OBS)."""
    K, trim = gains(theta)
    u = np.einsum("pjo,pmo->pmj", K, obs) + trim[:, None, :]
    return np.clip(u @ MIXER.T, -1.0, 1.0)


def evaluate(envs, theta: np.ndarray, starts: int, steps: int, seed: int) -> np.ndarray:
    """Mean return of each policy over its first episode on `starts` random starts."""
    population = theta.shape[0]
    obs, _ = envs.reset(seed=seed)
    total = np.zeros(population * starts)
    alive = np.ones(population * starts, dtype=bool)
    for _ in range(steps):
        a = policy_actions(theta, obs.reshape(population, starts, OBS))
        obs, reward, terminated, truncated, _ = envs.step(a.reshape(-1, 4).astype(np.float32))
        total += np.where(alive, reward, 0.0)
        alive &= ~(terminated | truncated)
    return total.reshape(population, starts).mean(axis=1)


def train(*, generations: int = 30, population: int = 128, starts: int = 4,
          steps: int = 200, elite: float = 0.1, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    envs = gymnasium.make_vec("QuadHover-v0", num_envs=population * starts,
                              vectorization_mode="vector_entry_point", gust=GUST,
                              episode_seconds=steps * 0.01, start_position=0.1,
                              start_velocity=0.1, start_angle=0.1, start_rate=0.1)
    mean, std = np.zeros(N_PARAMS), np.full(N_PARAMS, 3.0)
    n_elite = max(2, int(elite * population))
    for g in range(generations):
        theta = mean + std * rng.standard_normal((population, N_PARAMS))
        theta[0] = mean  # the mean itself competes, so that the best never gets lost
        returns = evaluate(envs, theta, starts, steps, seed=g)
        best = theta[np.argsort(returns)[-n_elite:]]
        mean, std = best.mean(axis=0), best.std(axis=0) + 0.3 * (1 - g / generations)
        print(f"generation {g:2d}: best return {returns.max():7.1f}, mean's {returns[0]:7.1f}")
    envs.close()
    return mean


def fly_the_gust(theta: np.ndarray, seconds: float = 6.0) -> float:
    """Largest distance from the target [m] over a flight from hover at the target through
    the gust."""
    env = gymnasium.make("QuadHover-v0", gust=GUST, start_position=0.0, start_velocity=0.0,
                         start_angle=0.0, start_rate=0.0, episode_seconds=seconds + 1.0)
    obs, _ = env.reset(seed=0)
    worst = 0.0
    for _ in range(round(seconds / 0.01)):
        a = policy_actions(theta[None], obs[None, None])[0, 0].astype(np.float32)
        obs, _, terminated, truncated, _ = env.step(a)
        worst = max(worst, float(np.linalg.norm(obs[:3])))
        if terminated or truncated:
            return float("inf")
    return worst


def main() -> None:
    start = time.perf_counter()
    theta = train()
    took = time.perf_counter() - start
    worst = fly_the_gust(theta)
    verdict = "within" if worst <= 0.05 else "NOT within"
    print(f"trained in {took:.1f} s; through the 1 N gust the policy stayed {worst * 100:.1f} cm "
          f"from the target at most ({verdict} 5 cm)")


if __name__ == "__main__":
    main()
