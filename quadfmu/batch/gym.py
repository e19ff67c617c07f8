"""Gymnasium environments over the batch core: learn to hover the paper's quadcopter.

``QuadHover-v0`` is registered with gymnasium on import of this module (without one,
``gymnasium.make("quadfmu.gym:QuadHover-v0")`` imports it), as a ``gymnasium.Env`` for one
vehicle and, as its vector entry point, a native ``gymnasium.vector.VectorEnv`` that steps N
vehicles in one C call (``fmu_src/batch/quad_gym.c``: actions, physics, observations, rewards,
terminations and resets), in the lane blocks of the batch core, with the FMU's physics bit
for bit.

    >>> import gymnasium, quadfmu.gym
    >>> env = gymnasium.make("QuadHover-v0")
    >>> envs = gymnasium.make_vec("QuadHover-v0", num_envs=4096,
    ...                           vectorization_mode="vector_entry_point")

The task (all of it options of both classes):

- observation (18 float32): position error from the target e_p = xi - xi_target [m] (3), the
  earth-frame velocity xi_dot [m/s] (3), the rotation matrix R of eq. (7), row-major (9),
  the body rates omega_B [rad/s] (3);
- action (4 float32 in [-1, 1]): normalised rotor speeds, n_k = n_hover (1 + action_scale a_k)
  with n_hover the speed that carries the weight (eq. 16); with ``params={"input_mode": 2}``
  (motors and battery) normalised throttles, throttle_k = t_hover (1 + action_scale a_k) with
  t_hover the throttle that holds n_hover at the start's pack voltage;
- control at 100 Hz over 1 ms physics steps (physics_steps=10, internal_step=1e-3);
- reward 1 - w_p |e_p| - w_v |xi_dot| - w_w |omega_B| - w_a |a|^2 per action;
- termination when the tilt exceeds ``tilt_limit`` or the vehicle leaves the box of half-side
  ``box`` about the target; truncation at ``episode_seconds`` (5 s);
- seeded random starts about hover at the target (``start_*`` spreads, uniform), one
  splitmix64 stream per vehicle;
- the extensions as ``params`` (any batch parameter, e.g. drag_lin, tau_rotor) and the
  disturbances as ``wind_E``, ``force_E`` and ``gust`` = (F_E, start [s], duration [s]).

Only ``gymnasium`` is needed beyond quadfmu (``pip install quadfmu[gym]``).
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping
from functools import lru_cache

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quadfmu import batch as batch_module
from quadfmu.batch import run_batch
from quadfmu.batch.library import _isa_index, _load
from quadfmu.batch.rows import _formulations, _parameter_rows
from quadfmu.checks import positive_number
from quadfmu.errors import OptionError
from quadfmu.model.parameters import hover_rpm

ENV_ID = "QuadHover-v0"

# quad_gym.c's config array, in order.
GYM_CONFIG = (
    "internal_step", "physics_steps", "max_steps", "target_X", "target_Y", "target_Z",
    "hover_input", "action_scale", "tilt", "box", "start_position", "start_velocity",
    "start_angle", "start_rate", "w_position", "w_velocity", "w_rate", "w_action",
    "wind_X", "wind_Y", "wind_Z", "force_X", "force_Y", "force_Z", "gust_X", "gust_Y",
    "gust_Z", "gust_start", "gust_duration", "autoreset",
)
OBSERVATION_SIZE = 18
REWARD_WEIGHTS = {"position": 1.0, "velocity": 0.2, "rate": 0.05, "action": 0.05}

_u8_p = np.ctypeslib.ndpointer(dtype=np.uint8, flags="C_CONTIGUOUS")
_f32_p = np.ctypeslib.ndpointer(dtype=np.float32, flags="C_CONTIGUOUS")
_f64_p = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")


@lru_cache(maxsize=4)
def _gym_library(path: str):
    lib = _load(path)
    lib.quad_gym_layout.restype = ctypes.c_int
    lib.quad_gym_layout.argtypes = [ctypes.POINTER(ctypes.c_int)] * 2
    n_cfg, n_obs = ctypes.c_int(), ctypes.c_int()
    lib.quad_gym_layout(ctypes.byref(n_cfg), ctypes.byref(n_obs))
    if (n_cfg.value, n_obs.value) != (len(GYM_CONFIG), OBSERVATION_SIZE):
        raise batch_module.BatchLibraryError(f"{path}: gym layout differs from quadfmu.gym")
    lib.quad_gym_size.restype = ctypes.c_long
    lib.quad_gym_size.argtypes = [ctypes.c_long]
    lib.quad_gym_init.restype = ctypes.c_int
    lib.quad_gym_init.argtypes = [_u8_p, ctypes.c_long, _f64_p, ctypes.c_int, _f64_p,
                                  ctypes.c_int]
    lib.quad_gym_reset.restype = None
    lib.quad_gym_reset.argtypes = [_u8_p, ctypes.c_void_p, ctypes.c_void_p, _f32_p]
    lib.quad_gym_step.restype = None
    lib.quad_gym_step.argtypes = [_u8_p, _f32_p, _f32_p, _f64_p, _u8_p, _u8_p]
    return lib


def _vector3(name: str, value) -> np.ndarray:
    arr = np.zeros(3) if value is None else np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise OptionError(f"{name} = {value!r} must be three finite numbers")
    return arr


class _Hover:
    """The C environment of n vehicles and the numpy buffers it fills."""

    def __init__(self, n: int, *, autoreset: bool, physics_steps: int = 10,
                 internal_step: float = 1e-3, episode_seconds: float = 5.0,
                 target=(0.0, 0.0, 1.0), action_scale: float = 0.25, tilt_limit: float = 1.0,
                 box: float = 2.0, start_position: float = 0.3, start_velocity: float = 0.3,
                 start_angle: float = 0.2, start_rate: float = 0.3,
                 reward_weights: Mapping[str, float] | None = None,
                 param_set: str = "paper", params: Mapping[str, float] | None = None,
                 formulation: int = 1, wind_E=None, force_E=None, gust=None,
                 isa: str | None = None, library=None):
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise OptionError(f"num_envs = {n!r} must be a positive integer")
        if not isinstance(physics_steps, (int, np.integer)) or physics_steps < 1:
            raise OptionError(f"physics_steps = {physics_steps!r} must be a positive integer")
        positive = batch_module.positive_option
        dt = physics_steps * positive("internal_step", internal_step)
        max_steps = max(1, round(positive("episode_seconds", episode_seconds) / dt))
        weights = {**REWARD_WEIGHTS, **(reward_weights or {})}
        unknown = set(weights) - set(REWARD_WEIGHTS)
        if unknown:
            raise OptionError(f"reward_weights: unknown {sorted(unknown)[0]!r}; "
                              f"use {', '.join(REWARD_WEIGHTS)}")
        # The batch path's own checks of parameters and formulation, for one vehicle.
        par, used = _parameter_rows(params, param_set, 1)
        form = _formulations(formulation, 1)
        n_hover = hover_rpm({k: used[k][0] for k in ("m", "g", "b")})
        hover_input = n_hover if used["input_mode"][0] == 1 else _hover_throttle(
            n_hover, {k: v[0] for k, v in used.items()}, library)
        gust_force, gust_start, gust_duration = np.zeros(3), 0.0, 0.0
        if gust is not None:
            try:
                gust_force, gust_start, gust_duration = gust
            except (TypeError, ValueError):
                raise OptionError(f"gust = {gust!r} must be (F_E, start, duration)") from None
            gust_force = _vector3("gust force", gust_force)
            gust_start, gust_duration = float(gust_start), positive("gust duration",
                                                                     gust_duration)
        config = {
            "internal_step": positive("internal_step", internal_step),
            "physics_steps": physics_steps, "max_steps": max_steps,
            **dict(zip(("target_X", "target_Y", "target_Z"), _vector3("target", target),
                       strict=True)),
            "hover_input": hover_input,
            "action_scale": positive("action_scale", action_scale),
            "tilt": positive("tilt_limit", tilt_limit), "box": positive("box", box),
            "start_position": start_position, "start_velocity": start_velocity,
            "start_angle": start_angle, "start_rate": start_rate,
            **{f"w_{k}": float(v) for k, v in weights.items()},
            **dict(zip(("wind_X", "wind_Y", "wind_Z"), _vector3("wind_E", wind_E),
                       strict=True)),
            **dict(zip(("force_X", "force_Y", "force_Z"), _vector3("force_E", force_E),
                       strict=True)),
            **dict(zip(("gust_X", "gust_Y", "gust_Z"), gust_force, strict=True)),
            "gust_start": gust_start, "gust_duration": gust_duration,
            "autoreset": 1.0 if autoreset else 0.0,
        }
        for name in ("start_position", "start_velocity", "start_angle", "start_rate"):
            positive_number(name, config[name], allow_zero=True)
        path = str(batch_module.ensure_library(library))
        self.lib = _gym_library(path)
        self.isa = _isa_index(self.lib, isa)
        self.isa_name = self.lib.quad_batch_isa_name(self.isa).decode()
        self.n = int(n)
        self.dt = physics_steps * config["internal_step"]
        self.hover_input = hover_input
        self.buffer = np.zeros(self.lib.quad_gym_size(self.n), dtype=np.uint8)
        cfg = np.array([config[name] for name in GYM_CONFIG], dtype=np.float64)
        if self.lib.quad_gym_init(self.buffer, self.n, np.ascontiguousarray(par[0]),
                                  int(form[0]), cfg, self.isa) != 0:
            raise OptionError(f"isa = {isa!r}: no such stepper in {path}")
        self.obs = np.zeros((self.n, OBSERVATION_SIZE), dtype=np.float32)
        self.rewards = np.zeros(self.n)
        self.terminated = np.zeros(self.n, dtype=np.uint8)
        self.truncated = np.zeros(self.n, dtype=np.uint8)

    def reset(self, seeds: np.ndarray | None, mask: np.ndarray | None = None) -> np.ndarray:
        seed_ptr = None if seeds is None else np.ascontiguousarray(seeds, np.uint64).ctypes.data
        mask_arr = None if mask is None else np.ascontiguousarray(mask, np.uint8)
        self.lib.quad_gym_reset(self.buffer, None if mask_arr is None else mask_arr.ctypes.data,
                                seed_ptr, self.obs)
        return self.obs

    def step(self, actions) -> None:
        a = np.ascontiguousarray(actions, dtype=np.float32)
        if a.shape != (self.n, 4):
            raise OptionError(f"actions must have shape ({self.n}, 4), got {a.shape}")
        self.lib.quad_gym_step(self.buffer, a, self.obs, self.rewards, self.terminated,
                               self.truncated)


def _hover_throttle(n_hover: float, values: dict, library) -> float:
    """The throttle that holds n_hover in steady state at the pack voltage it loads the pack
    to at the start: quadfmu.motors' inverse motor model at the V_batt the batch core reports
    for the settled start, twice (the voltage barely moves between the two)."""
    from quadfmu.model.motors import throttle_for_speed

    throttle = 0.5
    for _ in range(2):
        start = run_batch(throttle=[throttle] * 4, params=values, stop_time=0.01, step=0.01,
                          library=library)
        throttle = float(throttle_for_speed(n_hover, start["V_batt"][0, 0], values))
    return throttle


def _seeds(seed, n: int) -> np.ndarray:
    """n 64-bit stream seeds from one seed (or one per vehicle from a sequence)."""
    if isinstance(seed, (list, tuple, np.ndarray)):
        if len(seed) != n:
            raise OptionError(f"seed: {len(seed)} seeds for {n} environments")
        return np.array([np.random.SeedSequence(int(s)).generate_state(1, np.uint64)[0]
                         for s in seed], dtype=np.uint64)
    return np.random.SeedSequence(int(seed)).generate_state(n, np.uint64)


def _spaces():
    obs = spaces.Box(-np.inf, np.inf, (OBSERVATION_SIZE,), np.float32)
    act = spaces.Box(-1.0, 1.0, (4,), np.float32)
    return obs, act


class QuadHoverVectorEnv(VectorEnv):
    """N vehicles learning to hover, stepped together in one C call (see the module)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, *, render_mode=None, **options):
        if render_mode is not None:
            raise OptionError(f"render_mode = {render_mode!r}: QuadHover-v0 does not render")
        self.core = _Hover(num_envs, autoreset=True, **options)
        self.num_envs = self.core.n
        self.single_observation_space, self.single_action_space = _spaces()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        seeds = None if seed is None else _seeds(seed, self.num_envs)
        mask = None if options is None else options.get("reset_mask")
        return self.core.reset(seeds, mask).copy(), {}

    def step(self, actions):
        self.core.step(actions)
        c = self.core
        return (c.obs.copy(), c.rewards.copy(), c.terminated.astype(bool),
                c.truncated.astype(bool), {})


class QuadHoverEnv(gymnasium.Env):
    """One vehicle learning to hover (the vector env's core with N = 1, no autoreset)."""

    metadata = {"render_modes": []}

    def __init__(self, *, render_mode=None, **options):
        if render_mode is not None:
            raise OptionError(f"render_mode = {render_mode!r}: QuadHover-v0 does not render")
        self.core = _Hover(1, autoreset=False, **options)
        self.observation_space, self.action_space = _spaces()
        self.render_mode = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        # Without a seed, the next start comes from the env's own generator, which
        # super().reset seeded (or seeded at random once).
        stream = seed if seed is not None else int(self.np_random.integers(2**63))
        return self.core.reset(_seeds(stream, 1))[0].copy(), {}

    def step(self, action):
        self.core.step(np.asarray(action, dtype=np.float32).reshape(1, 4))
        c = self.core
        return (c.obs[0].copy(), float(c.rewards[0]), bool(c.terminated[0]),
                bool(c.truncated[0]), {})


def register_envs() -> None:
    """Registers QuadHover-v0 with gymnasium (idempotent)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="quadfmu.batch.gym:QuadHoverEnv",
                           vector_entry_point="quadfmu.batch.gym:QuadHoverVectorEnv")


register_envs()
