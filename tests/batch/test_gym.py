"""quadfmu.gym: QuadHover-v0 as gymnasium sees it, and its vector env flying the batch core's
physics."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import quadfmu.batch.gym as qgym
from quadfmu.batch import run_batch
from quadfmu.errors import OptionError


def make_vec(n, **options):
    return gymnasium.make_vec(qgym.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                              **options)


def test_single_env_passes_gymnasiums_checker():
    env = gymnasium.make("quadfmu.gym:" + qgym.ENV_ID)  # the module:id form imports it
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.shape == (18,) and env.action_space.shape == (4,)


def test_vector_env_is_native_and_batches_the_spaces():
    envs = make_vec(5)
    assert isinstance(envs.unwrapped, qgym.QuadHoverVectorEnv)
    obs, _ = envs.reset(seed=3)
    assert obs.shape == (5, 18) and obs.dtype == np.float32
    assert envs.action_space.shape == (5, 4)
    obs, reward, terminated, truncated, _ = envs.step(np.zeros((5, 4), np.float32))
    assert reward.shape == (5,) and terminated.dtype == bool and truncated.dtype == bool


def test_seeded_starts_repeat_and_differ_between_vehicles_and_seeds():
    envs = make_vec(16)
    a, _ = envs.reset(seed=11)
    b, _ = envs.reset(seed=11)
    c, _ = envs.reset(seed=12)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert len({tuple(row) for row in a[:, :3]}) == 16  # every vehicle starts elsewhere
    # Starts within the spreads: position within 0.3 m of the target on each axis.
    assert np.all(np.abs(a[:, :3]) <= 0.3)


def test_vector_env_flies_the_batch_cores_physics_bit_for_bit():
    """From hover at the target, constant actions: the env's observations are the batch
    path's outputs (the FMU's, bit for bit) rounded to float32."""
    n, steps = 3, 50
    envs = make_vec(n, start_position=0.0, start_velocity=0.0, start_angle=0.0,
                    start_rate=0.0, gust=((1.0, 0.0, -0.5), 0.2, 0.1))
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.2, 0.2, size=(n, 4)).astype(np.float32)
    positions = []
    for _ in range(steps):
        obs, _, terminated, _, _ = envs.step(actions)
        assert not terminated.any()
        positions.append(obs[:, :6].copy())
    n_hover = qgym.hover_rpm(qgym.batch_module.parameter_defaults())
    rpm = n_hover * (1.0 + 0.25 * actions.astype(np.float64))
    force = np.zeros((n, steps, 3))
    force[:, 20:30] = [1.0, 0.0, -0.5]  # the gust from 0.2 s for 0.1 s, at 10 ms per row
    batch = run_batch(rpm=np.repeat(rpm[:, None, :], steps, axis=1), F_E=force,
                      stop_time=steps * 0.01, step=0.01, rpm_interval=0.01,
                      initial={"Z": 1.0})
    expected = np.stack([batch[name][:, 1:] for name in
                         ("X", "Y", "Z", "Xdot", "Ydot", "Zdot")], axis=-1)
    expected[..., 2] -= 1.0  # the observation is the error from the target at Z = 1 m
    np.testing.assert_array_equal(np.stack(positions, axis=1),
                                  expected.astype(np.float32))
    assert np.ptp(expected[..., 0]) > 1e-3  # the gust moved them, by more than a millimetre


def test_an_env_whose_buffer_is_copied_elsewhere_flies_on_unchanged():
    """The C environment sits at a 64-byte boundary of its buffer (its blocks are aligned
    for the vector loads); a copy of the buffer at another alignment (deepcopy, pickling)
    must fly on exactly as the original does."""
    envs = [make_vec(11) for _ in range(2)]
    rng = np.random.default_rng(3)
    for env in envs:
        env.reset(seed=5)
    for k in range(12):
        if k == 4:  # move the second env's buffer to an address 8 bytes past a 64-byte one
            core = envs[1].unwrapped.core
            raw = np.zeros(core.buffer.size + 128, dtype=np.uint8)
            start = (-raw.ctypes.data) % 64 + 8
            moved = raw[start:start + core.buffer.size]
            moved[:] = core.buffer
            assert (moved.ctypes.data - core.buffer.ctypes.data) % 64 != 0
            core.buffer = moved
        actions = rng.uniform(-0.3, 0.3, size=(11, 4)).astype(np.float32)
        a, b = (env.step(actions) for env in envs)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
    assert np.ptp(a[0][:, 2]) > 0  # the vehicles moved apart


def test_a_tumbling_vehicle_terminates_and_resets_on_its_next_step():
    envs = make_vec(2, episode_seconds=0.5)
    envs.reset(seed=1)
    full = np.array([[0.0, -1.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]], np.float32)
    taken = 0
    for _ in range(40):
        obs, reward, terminated, truncated, _ = envs.step(full)
        taken += 1
        if terminated[0]:
            break
    assert terminated[0] and not terminated[1], "full roll must tip vehicle 0 over"
    obs, reward, terminated, truncated, _ = envs.step(full)
    assert reward[0] == 0.0 and not terminated[0] and np.all(np.abs(obs[0, :3]) <= 0.3)
    # Vehicle 1 flies on, and is cut off at 0.5 s = 50 actions.
    taken += 1
    while not truncated[1]:
        obs, reward, terminated, truncated, _ = envs.step(np.zeros((2, 4), np.float32))
        taken += 1
    assert taken == 50


def test_learnt_kind_of_controller_holds_hover_and_earns_more_than_doing_nothing():
    """The reward ranks flights: a PD hover controller (the structure of
    examples/learn_hover_cem.py) earns more than constant hover speeds."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "examples" / "learn_hover_cem.py"
    spec = importlib.util.spec_from_file_location("learn_hover_cem", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    pd = np.array([[-4, -2.8, 3, 3, -6, -0.8, -3, -3, 6, -0.8, -0.6, -0.3, 0]], float)
    idle = np.zeros_like(pd)
    envs = make_vec(2 * 8, episode_seconds=2.0)
    returns = example.evaluate(envs, np.concatenate([pd, idle]), 8, 200, seed=0)
    assert returns[0] > 150 > returns[1]  # of at most 200: hover earns close to 1 per step


def test_motors_take_throttles_and_hover_near_the_trim():
    """With input_mode 2 the actions are throttles about the hover throttle: zero actions from
    rest at the target hold the height within a few centimetres for a second."""
    envs = make_vec(2, params={"input_mode": 2}, start_position=0.0, start_velocity=0.0,
                    start_angle=0.0, start_rate=0.0)
    envs.reset(seed=0)
    for _ in range(100):
        obs, _, terminated, _, _ = envs.step(np.zeros((2, 4), np.float32))
    assert not terminated.any()
    # The trim is the steady state of the start; the pack sags a little as it discharges.
    assert np.all(np.abs(obs[:, 2]) < 0.05)  # m: 5 cm in 1 s
    assert 0.0 < envs.unwrapped.core.hover_input < 1.0


@pytest.mark.parametrize("options, words", [
    ({"physics_steps": 0}, "physics_steps = 0"),
    ({"gust": (1.0, 2.0)}, "gust = (1.0, 2.0)"),
    ({"reward_weights": {"height": 1.0}}, "unknown 'height'"),
    ({"isa": "mmx"}, "isa = 'mmx'"),
])
def test_bad_env_options_are_named(options, words):
    with pytest.raises(OptionError) as info:
        qgym.QuadHoverVectorEnv(2, **options)
    assert words in str(info.value)


def test_rewards_are_the_documented_formula_of_the_observations_and_clipped_actions():
    """reward = 1 - w_p |e_p| - w_v |xi_dot| - w_w |omega_B| - w_a |a|^2 of the observation
    returned (float32, summed in double) and the action clipped to [-1, 1], evaluated here in
    the C code's order: exact equality, for 13 vehicles (a full block and a partial one)."""
    from quadfmu.batch.gym import REWARD_WEIGHTS

    envs = gymnasium.make_vec("QuadHover-v0", num_envs=13, vectorization_mode="vector_entry_point")
    envs.reset(seed=5)
    rng = np.random.default_rng(5)
    for _ in range(3):
        actions = rng.uniform(-1.5, 1.5, size=(13, 4)).astype(np.float32)  # some clipped
        obs, rewards, *_ = envs.step(actions)
        o = obs.astype(np.float64)
        a = np.clip(actions.astype(np.float64), -1.0, 1.0)

        def norm(cols, o=o):
            total = np.zeros(13)
            for j in cols:
                total = total + o[:, j] * o[:, j]
            return np.sqrt(total)

        u = np.zeros(13)
        for k in range(4):
            u = u + a[:, k] * a[:, k]
        w = REWARD_WEIGHTS
        expected = (1.0 - w["position"] * norm(range(3)) - w["velocity"] * norm(range(3, 6))
                    - w["rate"] * norm(range(15, 18)) - w["action"] * u)
        np.testing.assert_array_equal(rewards, expected)
    envs.close()
