"""The Gymnasium environment: env_checker, registration, masks, penalties, termination, MaskablePPO."""
from __future__ import annotations

import dataclasses
import warnings

import gymnasium
import numpy as np
import pytest

from etruck_opt.generate import generate_instance
from etruck_opt.network import synthetic
from etruck_opt.policies.base import Decision
from etruck_opt.policies.heuristic import FleetHeuristic
from etruck_opt.sim.engine import FAILED
from etruck_opt.sim.env import ENV_ID, EtruckEnv
from tests.helpers import build, queue_instance, random_instance, shipped


def _mask_of(sim) -> np.ndarray:
    m = np.zeros(sim.space.n, dtype=bool)
    m[list(sim.feasible)] = True
    return m


@pytest.fixture(scope="module")
def inst10():
    return shipped("10T3S")


def test_env_checker_passes(inst10):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. unbounded Box bounds; errors still raise
        check_env(EtruckEnv(inst10), skip_render_check=True)
        check_env(EtruckEnv(build(queue_instance(3, 1))), skip_render_check=True)


def test_registered_id_works_with_make(inst10):
    assert ENV_ID == "etruck_opt/Fleet-v0"
    env = gymnasium.make(ENV_ID, instance=inst10)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert isinstance(env.action_space, gymnasium.spaces.Discrete)
    mask = env.unwrapped.action_masks()
    a = int(np.flatnonzero(mask)[0])
    obs, r, term, trunc, info = env.step(a)
    assert env.observation_space.contains(obs)
    assert isinstance(r, float) and not term and not trunc
    env.close()


def test_action_masks_equal_feasible_set_every_step(inst10):
    env = EtruckEnv(inst10)
    obs, info = env.reset(seed=1)
    rng = np.random.default_rng(0)
    steps = 0
    done = False
    while not done:
        sim = env.unwrapped.sim
        mask = env.action_masks()
        assert mask.dtype == bool and mask.shape == (env.action_space.n,)
        assert np.array_equal(mask, _mask_of(sim))
        assert np.array_equal(info["action_mask"], mask)
        assert info["truck"] == sim.active
        assert np.array_equal(obs[: env.action_space.n], mask.astype(np.float32))  # feasibility slot of the obs
        a = int(rng.choice(np.flatnonzero(mask)))
        obs, r, term, trunc, info = env.step(a)
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        done = term or trunc
        steps += 1
    assert "episode_metrics" in info
    assert not env.action_masks().any()  # nothing to decide after the end


def test_infeasible_action_fails_the_truck_with_penalty(inst10):
    env = EtruckEnv(inst10)
    env.reset(seed=0)
    sim = env.sim
    i = sim.active
    bad = int(np.flatnonzero(~env.action_masks())[0])
    _, r, term, trunc, info = env.step(bad)
    assert sim.status[i] == FAILED
    assert sim.fail_reason[i] == "infeasible action chosen"
    # at hour 0 nothing else is accrued before the next decision (also at hour 0): exactly λ3
    assert sim.t == 0.0
    assert r == pytest.approx(inst10.decision.reward.failure)
    assert not term and not trunc
    assert sim.metrics().failures == 1


def test_terminated_when_all_trucks_finish():
    inst = shipped("1T3S").deterministic()
    env = EtruckEnv(inst)
    env.reset(seed=0)
    h = FleetHeuristic()
    term = trunc = False
    total = 0.0
    while not (term or trunc):
        a = h.act(Decision(env.sim))
        _, r, term, trunc, info = env.step(a)
        total += r
    assert term and not trunc
    assert info["episode_metrics"]["success"] == 1.0
    assert info["episode_metrics"]["reward"] == pytest.approx(total)
    assert info["episode_metrics"]["deliveries"] == 3


def test_truncated_by_step_limit(inst10):
    inst = dataclasses.replace(inst10, decision=dataclasses.replace(inst10.decision, max_steps=3))
    env = EtruckEnv(inst)
    env.reset(seed=0)
    flags = []
    for _ in range(3):
        a = int(np.flatnonzero(env.action_masks())[0])
        _, _, term, trunc, info = env.step(a)
        flags.append((term, trunc))
    assert flags == [(False, False), (False, False), (False, True)]
    assert info["episode_metrics"]["truncated"]
    assert info["episode_metrics"]["steps"] == 3


def test_truncated_by_time_limit(inst10):
    inst = dataclasses.replace(inst10, decision=dataclasses.replace(inst10.decision, max_time_h=0.5))
    env = EtruckEnv(inst)
    env.reset(seed=0)
    term = trunc = False
    n = 0
    while not (term or trunc):
        _, _, term, trunc, info = env.step(int(np.flatnonzero(env.action_masks())[0]))
        n += 1
    assert trunc and not term
    assert env.sim.t == pytest.approx(0.5)
    assert n >= len(inst.trucks)  # every truck decided at least once at hour 0
    m = info["episode_metrics"]
    # every truck was busy (driving, charging, …) for the whole half hour; reward books exactly that
    assert m["total_time_h"] == pytest.approx(0.5 * len(inst.trucks))
    assert m["reward"] == pytest.approx(-0.5 * len(inst.trucks) + 500.0 * m["deliveries"] - 1000.0 * m["failures"])


def test_reset_seed_is_reproducible(inst10):
    env = EtruckEnv(inst10)

    def rollout(seed):
        obs, _ = env.reset(seed=seed)
        out = [obs.copy()]
        rewards = []
        for _ in range(40):
            obs, r, term, trunc, _ = env.step(int(np.flatnonzero(env.action_masks())[-1]))
            out.append(obs.copy())
            rewards.append(r)
            if term or trunc:
                break
        return out, rewards

    o1, r1 = rollout(7)
    o2, r2 = rollout(7)
    assert r1 == r2 and all(np.array_equal(a, b) for a, b in zip(o1, o2))
    o3, r3 = rollout(8)
    assert r3 != r1 or not all(np.array_equal(a, b) for a, b in zip(o1, o3))


def test_generator_mode():
    net = synthetic(0)
    env = EtruckEnv(generator=lambda s: generate_instance(net, 3, 2, "sequential", s))
    obs, _ = env.reset(seed=1)
    starts1 = [t.start for t in env.sim.instance.trucks]
    assert env.observation_space.contains(obs)
    obs, _ = env.reset(seed=2)
    starts2 = [t.start for t in env.sim.instance.trucks]
    assert starts1 != starts2  # a fresh instance per reset
    obs, _ = env.reset(seed=1)
    assert [t.start for t in env.sim.instance.trucks] == starts1
    for _ in range(5):
        mask = env.action_masks()
        _, _, term, trunc, _ = env.step(int(np.flatnonzero(mask)[0]))
        if term or trunc:
            break
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(EtruckEnv(generator=lambda s: generate_instance(net, 2, 2, "sequential", s)), skip_render_check=True)


def test_generator_changing_action_space_is_refused():
    net = synthetic(0)
    env = EtruckEnv(generator=lambda s: generate_instance(net, 2, 1 + s % 2, "sequential", s))
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.reset(seed=1)


def test_needs_instance_or_generator():
    with pytest.raises(ValueError):
        EtruckEnv()


def test_maskable_ppo_learns_briefly():
    sb3_contrib = pytest.importorskip("sb3_contrib")
    import torch

    torch.set_num_threads(1)
    env = EtruckEnv(random_instance(0, 2, 2, "sequential"))
    model = sb3_contrib.MaskablePPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, verbose=0,
                                    device="cpu")
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(None, []))  # no /tmp/SB3-* folder
    model.learn(128)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, action_masks=env.action_masks(), deterministic=True)
    assert env.action_masks()[int(action)]


def test_terminal_step_at_the_step_limit_is_terminated_not_truncated():
    from tests.helpers import instance_dict

    inst = build(instance_dict(uncertainty={"enabled": False}))  # one truck
    inst = dataclasses.replace(inst, decision=dataclasses.replace(inst.decision, max_steps=1))
    env = EtruckEnv(inst)
    env.reset(seed=0)
    bad = int(np.flatnonzero(~env.action_masks())[0])
    _, r, term, trunc, _ = env.step(bad)  # the only truck fails: nothing is left to simulate
    assert env.sim.status[0] == FAILED and r == pytest.approx(-1000.0)
    assert (term, trunc) == (True, False)  # got (False, True)
