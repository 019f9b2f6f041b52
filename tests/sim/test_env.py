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


def test_env_checker_passes_without_a_warning(inst10):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning (unbounded Box, render fps, ...) fails the test
        for inst in (inst10, build(queue_instance(3, 1))):
            env = gymnasium.make(ENV_ID, instance=inst)  # with a spec, so the render modes are checked too
            check_env(env.unwrapped)
            env.close()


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
        warnings.simplefilter("error")  # bounds hold for every drawn instance; no spec here, so no render check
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


# ---------------------------------------------------------------- registration, masks, bounds, rendering

def test_import_etruck_opt_registers_the_env_without_loading_the_simulator():
    import json
    import subprocess
    import sys

    from tests.helpers import ROOT

    code = ("import json, sys, gymnasium, etruck_opt; "
            "print(json.dumps(['etruck_opt/Fleet-v0' in gymnasium.registry, "
            "sorted(m for m in ('torch', 'pyomo', 'ortools', 'cvxpy') if m in sys.modules), "
            "'etruck_opt.sim.env' in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    registered, heavy, sim_loaded = json.loads(out.stdout)
    assert registered and heavy == [] and not sim_loaded


def test_make_takes_a_path_or_an_instance_and_runs_an_episode_without_warnings():
    from tests.helpers import INSTANCES

    for instance in (INSTANCES / "1T3S.json", str(INSTANCES / "5T3S.json"), shipped("5T3S")):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the passive checker warns on an observation outside its space
            env = gymnasium.make(ENV_ID, instance=instance)
            obs, info = env.reset(seed=2)
            done, steps = False, 0
            while not done:
                assert env.observation_space.contains(obs)
                a = int(np.flatnonzero(info["action_mask"])[-1])
                obs, r, term, trunc, info = env.step(a)
                done, steps = term or trunc, steps + 1
            env.close()
        assert steps > 0 and info["episode_metrics"]["deliveries"] > 0


def test_the_mask_is_found_the_way_sb3_contrib_looks_for_it(inst10):
    from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported

    env = gymnasium.make(ENV_ID, instance=inst10)
    assert env.unwrapped is not env  # wrapped by make: the mask must still be reachable
    assert is_masking_supported(env)
    _, info = env.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(30):
        mask = get_action_masks(env)
        assert np.array_equal(mask, env.unwrapped.action_masks())
        assert np.array_equal(mask, info["action_mask"])
        assert np.array_equal(mask, _mask_of(env.unwrapped.sim))
        _, _, term, trunc, info = env.step(int(rng.choice(np.flatnonzero(mask))))
        if term or trunc:
            break


def test_observation_bounds_are_finite_and_the_queue_bound_is_the_fleet():
    from etruck_opt.sim.observation import FlatObserver

    env = EtruckEnv(build(queue_instance(6, 1)))
    space = env.observation_space
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    A, C = env.action_space.n, len(env.sim.ports)
    queue = slice(3 * A + C, 3 * A + 2 * C)
    assert (space.high[queue] == 6).all()
    others = np.ones(space.shape, dtype=bool)
    others[queue] = False
    assert (space.low == 0).all() and (space.high[others] == 1).all()
    # with 6 trucks on a 1-port charger the queue is longer than the ports: the bound is not a clip at 1
    env.reset(seed=0)
    obs_max = np.zeros(space.shape, dtype=np.float32)
    done = False
    while not done:
        raw = FlatObserver(env.sim)
        obs = raw.observe()
        assert space.contains(obs)
        obs_max = np.maximum(obs_max, obs)
        _, _, term, trunc, _ = env.step(int(np.flatnonzero(env.action_masks())[-1]))
        done = term or trunc
    assert obs_max[queue].max() > 1


def test_a_generator_with_a_larger_fleet_than_the_first_is_refused():
    net = synthetic(0)
    env = EtruckEnv(generator=lambda s: generate_instance(net, 2 + s, 2, "sequential", s))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="trucks"):
        env.reset(seed=1)


def test_render_ansi_and_human(inst10, capsys):
    env = gymnasium.make(ENV_ID, instance=inst10, render_mode="ansi")
    env.reset(seed=0)
    sim = env.unwrapped.sim
    text = env.render()
    lines = text.splitlines()
    assert lines[0].startswith("t = 0.00 h")
    for t in inst10.trucks:
        assert any(line[1:].startswith(t.id + " ") for line in lines)
    active = inst10.trucks[sim.active].id
    assert f"*{active} " in text and f"truck {active} decides:" in text
    for a in sim.feasible:
        assert f"{a}: {sim.space.describe(sim, sim.active, a)}" in lines[-1]
    while True:
        _, _, term, trunc, _ = env.step(int(np.flatnonzero(env.unwrapped.action_masks())[0]))
        if term or trunc:
            break
    assert "episode over" in env.render().splitlines()[0]
    human = gymnasium.make(ENV_ID, instance=inst10, render_mode="human")
    capsys.readouterr()
    human.reset(seed=0)
    assert capsys.readouterr().out.startswith("t = 0.00 h")
    assert EtruckEnv(inst10).render() is None  # no render mode: nothing
    with pytest.raises(ValueError, match="render_mode"):
        EtruckEnv(inst10, render_mode="rgb_array")
