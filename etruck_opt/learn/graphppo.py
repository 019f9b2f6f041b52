"""GraphPPO (paper §4.3, Algorithm 1): PPO with the graph actor-critic on variable action sets.

Many simulators are stepped together and one batched forward serves them all. A rollout collects
at least `n_steps` decisions per environment and always finishes the episodes it started, so that
advantages need no bootstrap across rollouts. Training stops after the rollout that reaches the
asked number of steps; the last one is sized to what is left, so it ends past it by at most the
tail of one episode per environment used. Every reset draws a fresh instance (the paper's
protocol), from one setting or, with several settings, from one chosen at random per episode.

Credit ("credit"):
  fleet  the paper's: the reward of a decision is everything realised until the next decision of
         any truck; γ per decision step.
  truck  (default) each truck's decisions form their own chain: the reward of a decision is that
         truck's own time, deliveries and failure until its next decision (the fleet reward splits
         exactly into such per-truck terms). Same objective, far less noise from the other trucks.

Seeds: training scenarios are drawn from a generator seeded by `seed`, at ≥ TRAIN_SEED_BASE;
periodic validation uses seeds VALID_SEED_BASE + k; the card's test evaluation uses seeds 0..n−1
(as `etruck simulate --seed 0 --scenarios n`). The three never overlap.
"""
from __future__ import annotations

import csv
import math
import os
import statistics
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from ..instance import Instance
from ..scenarios import ScenarioSource, Setting
from ..sim.engine import FAILED, Simulator
from ..sim.metrics import card_summary
from .charge_menu import take
from .checkpoint import load_checkpoint, load_state, save_checkpoint
from .config import PPOConfig
from .graph_net import GraphActorCritic, NetConfig, choose, entropy, log_probs
from .graph_obs import GRAPH_LAYOUT, GraphBuilder, collate

TRAIN_SEED_BASE = 1_000_000_000
VALID_SEED_BASE = 100_000_000


@dataclass
class TrainState:
    """Progress of a training run (saved in the checkpoint, so that it can resume)."""

    step: int = 0
    episodes: int = 0
    updates: int = 0
    wall_s: float = 0.0
    best_score: float = -math.inf
    best_step: int = 0
    history: list = field(default_factory=list)


# ---------------------------------------------------------------------------------------- envs

class _Env:
    """One simulator plus the bookkeeping of the decision chains of its current episode."""

    def __init__(self, source: ScenarioSource, rng: np.random.Generator, net: NetConfig):
        self.source = source
        self.rng = rng
        self.net = net
        self.sim: Simulator | None = None
        self.steps = 0  # decisions in the current rollout
        self.reset()

    def reset(self) -> None:
        k = int(self.rng.integers(len(self.source.settings)))
        seed = TRAIN_SEED_BASE + int(self.rng.integers(2**40))
        inst = self.source.make(seed, k)
        self.sim = Simulator(inst)
        self.sim.reset(seed)
        self.builder = GraphBuilder.for_net(self.sim, self.net)
        sim = self.sim
        self.w = (sim.w_del, sim.w_time, sim.w_fail)
        # truck → (buffer index of its last decision, its cumulative reward then)
        self.open: dict[int, tuple[int, float]] = {}
        self.prev = -1

    def truck_return(self, i: int) -> float:
        """Truck i's share of the fleet reward so far (deliveries, booked time, failure)."""
        sim = self.sim
        w_del, w_time, w_fail = self.w
        return w_del * sim.done_count[i] - w_time * sim.last_t[i] + (w_fail if sim.status[i] == FAILED else 0.0)


class _Buffer:
    def __init__(self):
        self.graphs: list = []
        self.slot: list[int] = []
        self.logp: list[float] = []
        self.value: list[float] = []
        self.reward: list[float] = []
        self.next: list[int] = []

    def add(self, g, slot: int, logp: float, value: float) -> int:
        self.graphs.append(g)
        self.slot.append(slot)
        self.logp.append(logp)
        self.value.append(value)
        self.reward.append(0.0)
        self.next.append(-1)
        return len(self.graphs) - 1

    def __len__(self) -> int:
        return len(self.graphs)


def gae(reward: np.ndarray, value: np.ndarray, nxt: np.ndarray, gamma: float, lam: float) -> np.ndarray:
    """GAE along decision chains: nxt[k] is the index of the next decision of k's chain (> k), −1 at the end."""
    adv = np.zeros(len(reward))
    for k in range(len(reward) - 1, -1, -1):
        n = nxt[k]
        if n >= 0:
            adv[k] = reward[k] + gamma * value[n] - value[k] + gamma * lam * adv[n]
        else:
            adv[k] = reward[k] - value[k]
    return adv


# ------------------------------------------------------------------------------------- evaluation

def evaluate_model(model: GraphActorCritic, make: Callable[[int], Instance], seeds: list[int], greedy: bool = True,
                   parallel: int = 32, sample_seed: int = 0) -> list:
    """Run the policy on the scenarios `seeds` (instance make(seed), noise seed), many in lockstep
    with one batched forward per step. Returns the EpisodeMetrics in the order of `seeds`."""
    threads = torch.get_num_threads()
    if threads != 1:  # small batches: threads only add synchronisation
        torch.set_num_threads(1)
    try:
        return _evaluate_model(model, make, seeds, greedy, parallel, sample_seed)
    finally:
        if threads != 1:
            torch.set_num_threads(threads)
        model.train()


def _evaluate_model(model: GraphActorCritic, make: Callable[[int], Instance], seeds: list[int], greedy: bool,
                    parallel: int, sample_seed: int) -> list:
    out: list = [None] * len(seeds)
    gen = torch.Generator().manual_seed(sample_seed)
    model.eval()
    for lo in range(0, len(seeds), parallel):
        chunk = list(range(lo, min(lo + parallel, len(seeds))))
        sims, builders, spent = {}, {}, {}
        for j in chunk:
            sim = Simulator(make(seeds[j]))
            sim.reset(seeds[j])
            sims[j], builders[j], spent[j] = sim, GraphBuilder.for_net(sim, model.cfg), 0.0
        live = [j for j in chunk if not sims[j].done]
        while live:
            t0 = time.perf_counter()
            graphs = [builders[j].build() for j in live]
            batch = collate(graphs)
            with torch.inference_mode():
                logits, _ = model(batch, value=False)
                slots = choose(logits, greedy, gen)
            acts = batch.actions.gather(1, slots.unsqueeze(1)).squeeze(1).tolist()
            share = (time.perf_counter() - t0) / len(live)
            for j, a, g in zip(live, acts, graphs):
                spent[j] += share
                take(sims[j], a, g.need_h)
            live = [j for j in live if not sims[j].done]
        for j in chunk:
            out[j] = sims[j].metrics(spent[j])
    return out


def evaluate_policy(policy: Any, make: Callable[[int], Instance], seeds: list[int]) -> list:
    """Any Policy object (heuristic, SB3 wrappers) through the standard runner."""
    from ..sim.runner import run_episode

    out = []
    sim = None
    for s in seeds:
        inst = make(s)
        if sim is None or sim.instance is not inst:
            sim = Simulator(inst)
        out.append(run_episode(sim, policy, s))
    return out


# ---------------------------------------------------------------------------------------- trainer

class GraphPPOTrainer:
    """Train, validate, checkpoint and resume a GraphPPO policy."""

    def __init__(self, source: ScenarioSource, seed: int = 0, cfg: PPOConfig | None = None,
                 net: NetConfig | None = None, out: str | os.PathLike = "models/graphppo.pt",
                 log: str | os.PathLike | None = None, quiet: bool = False, threads: int = 1):
        self.source = source
        self.threads = max(1, int(threads))
        self.seed = seed
        self.cfg = cfg or PPOConfig()
        if self.cfg.credit not in ("truck", "fleet"):
            raise ValueError("credit must be 'truck' or 'fleet'")
        self.out = Path(out)
        self.log = Path(log) if log else self.out.with_suffix(".csv")
        self.quiet = quiet
        torch.manual_seed(seed)
        self.model = GraphActorCritic(net or NetConfig())
        self.opt = torch.optim.Adam(self.model.parameters(), lr=self.cfg.lr, eps=1e-5)
        self.rng = np.random.default_rng(seed)
        self.state = TrainState()
        self.best_model = None
        self._envs: list[_Env] | None = None
        self._baseline: dict[int, dict] = {}

    # -------------------------------------------------------------- persistence
    def payload(self) -> dict:
        """Everything a checkpoint holds: weights (current and best), optimiser, configs, RNG states."""
        return {
            "method": "graphppo", "layout": dict(GRAPH_LAYOUT), "net": self.model.cfg.to_dict(),
            "model": self.model.state_dict(),
            "best_model": self.best_model if self.best_model is not None else self.model.state_dict(),
            "optimizer": self.opt.state_dict(), "ppo": asdict(self.cfg),
            "train": {**asdict(self.state), "seed": self.seed, "network": self.source.network_spec,
                      "settings": [asdict(s) for s in self.source.settings],
                      "np_rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state()},
        }

    def save(self, card_extra: dict | None = None) -> None:
        """Write the checkpoint and its card (`card_extra` added to the card)."""
        save_checkpoint(self.out, self.payload(), self.card(card_extra))

    def card(self, extra: dict | None = None) -> dict:
        """The model card: what was trained on which settings, for how long, with which sizes."""
        st = self.state
        settings = self.source.settings
        card = {
            "method": "graphppo", "file": self.out.name,
            "setting": settings[0].name if len(settings) == 1 else "mixed",
            "settings": [s.name for s in settings], "mode": sorted({s.mode for s in settings}),
            "trucks": [s.trucks for s in settings], "stops": [s.stops for s in settings],
            "general": len(settings) > 1, "network": self.source.network_name,
            "steps": st.step, "episodes": st.episodes, "updates": st.updates, "seed": self.seed,
            "wall_time_s": round(st.wall_s, 1), "best_validation_step": st.best_step,
            "layout": GRAPH_LAYOUT["version"], "net": self.model.cfg.to_dict(), "ppo": asdict(self.cfg),
            "torch": torch.__version__,
        }
        if extra:
            card.update(extra)
        return card

    @classmethod
    def resume(cls, path: str | os.PathLike, quiet: bool = False, log: str | os.PathLike | None = None,
               network: str | None = None, threads: int = 1) -> "GraphPPOTrainer":
        """Continue training from a checkpoint (`network` replaces the stored network reference)."""
        data = load_checkpoint(path, method="graphppo", layout=dict(GRAPH_LAYOUT))
        tr = data.get("train")
        if not isinstance(tr, dict) or "optimizer" not in data:
            from ..errors import InstanceError

            raise InstanceError(path, "train", "the checkpoint holds no training state to resume")
        settings = [Setting(**s) for s in tr["settings"]]
        source = ScenarioSource(network or tr["network"], settings)
        cfg = PPOConfig(**data["ppo"])
        self = cls(source, tr["seed"], cfg, NetConfig(**data["net"]), path, log, quiet, threads)
        load_state(self.model, data["model"], path)
        self.best_model = data.get("best_model")
        self.opt.load_state_dict(data["optimizer"])
        self.rng.bit_generator.state = tr["np_rng"]
        torch.set_rng_state(tr["torch_rng"])
        fields = TrainState.__dataclass_fields__
        self.state = TrainState(**{k: v for k, v in tr.items() if k in fields})
        return self

    # -------------------------------------------------------------- rollout
    def _collect(self, left: int | None = None) -> tuple[_Buffer, list]:
        """One rollout; with `left` steps still to train, only as many environments and decisions
        per environment as cover them (at most a full rollout)."""
        cfg = self.cfg
        if self._envs is None:
            self._envs = [_Env(self.source, np.random.default_rng(self.rng.integers(2**63)),
                               self.model.cfg) for _ in range(cfg.n_envs)]
        envs = self._envs
        per_env = cfg.n_steps
        if left is not None and left < cfg.n_envs * cfg.n_steps:
            k = max(1, math.ceil(left / cfg.n_steps))
            envs, per_env = envs[:k], max(1, math.ceil(left / k))
        for e in envs:
            e.steps = 0
            if e.sim.done:
                e.reset()
        buf = _Buffer()
        episodes: list = []
        scale = cfg.reward_scale
        truck_credit = cfg.credit == "truck"
        live = list(envs)
        while live:
            graphs = [e.builder.build() for e in live]
            batch = collate(graphs)
            with torch.no_grad():
                logits, values = self.model(batch)
                logp_all = log_probs(logits)
                slots = choose(logits, greedy=False)
            lp = logp_all.gather(1, slots.unsqueeze(1)).squeeze(1).tolist()
            acts = batch.actions.gather(1, slots.unsqueeze(1)).squeeze(1).tolist()
            vals = values.tolist()
            slots_l = slots.tolist()
            still = []
            for k, e in enumerate(live):
                sim = e.sim
                idx = buf.add(graphs[k], slots_l[k], lp[k], vals[k])
                if truck_credit:
                    i = sim.active
                    c_now = e.truck_return(i)
                    prev = e.open.get(i)
                    if prev is not None:
                        buf.reward[prev[0]] = (c_now - prev[1]) * scale
                        buf.next[prev[0]] = idx
                    e.open[i] = (idx, c_now)
                    take(sim, acts[k], graphs[k].need_h)
                else:
                    if e.prev >= 0:
                        buf.next[e.prev] = idx
                    buf.reward[idx] = take(sim, acts[k], graphs[k].need_h) * scale
                    e.prev = idx
                e.steps += 1
                if sim.done:
                    if truck_credit:
                        for i, (j, c0) in e.open.items():
                            buf.reward[j] = (e.truck_return(i) - c0) * scale
                    episodes.append(sim.metrics())
                    self.state.episodes += 1
                    if e.steps >= per_env:
                        continue
                    e.reset()
                still.append(e)
            live = still
        return buf, episodes

    # -------------------------------------------------------------- update
    def _update(self, buf: _Buffer) -> dict:
        cfg = self.cfg
        value = np.asarray(buf.value)
        adv = gae(np.asarray(buf.reward), value, np.asarray(buf.next), cfg.gamma, cfg.gae_lambda)
        ret = adv + value
        N = len(buf)
        slot_t = torch.tensor(buf.slot)
        old_lp = torch.tensor(buf.logp, dtype=torch.float32)
        adv_t = torch.tensor(adv, dtype=torch.float32)
        ret_t = torch.tensor(ret, dtype=torch.float32)
        stats = {"loss_pi": 0.0, "loss_v": 0.0, "entropy": 0.0, "approx_kl": 0.0, "clip_frac": 0.0}
        n_mb = 0
        for _ in range(cfg.epochs):
            perm = self.rng.permutation(N)
            for lo in range(0, N, cfg.minibatch):
                mb = perm[lo:lo + cfg.minibatch]
                if len(mb) < 2:
                    continue
                batch = collate([buf.graphs[i] for i in mb])
                idx = torch.from_numpy(mb)
                logits, v = self.model(batch)
                logp_all = log_probs(logits)
                lp = logp_all.gather(1, slot_t[idx].unsqueeze(1)).squeeze(1)
                ratio = torch.exp(lp - old_lp[idx])
                a = adv_t[idx]
                a = (a - a.mean()) / (a.std() + 1e-8)
                pg = -torch.min(ratio * a, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * a).mean()
                lv = (v - ret_t[idx]).pow(2).mean()
                ent = entropy(logp_all.masked_fill(~batch.a_mask, 0.0)).mean()
                loss = pg + cfg.vf_coef * lv - cfg.ent_coef * ent
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.max_grad_norm)
                self.opt.step()
                with torch.no_grad():
                    lr_ = lp - old_lp[idx]
                    stats["approx_kl"] += float(((ratio - 1) - lr_).mean())
                    stats["clip_frac"] += float(((ratio - 1).abs() > cfg.clip).float().mean())
                stats["loss_pi"] += float(pg.detach())
                stats["loss_v"] += float(lv.detach())
                stats["entropy"] += float(ent.detach())
                n_mb += 1
        return {k: v / max(n_mb, 1) for k, v in stats.items()}

    # -------------------------------------------------------------- validation
    def validate(self, n: int | None = None, base: int = VALID_SEED_BASE, with_baseline: bool = True) -> dict:
        """Greedy policy on held-out seeds, per setting; the strongest fleet heuristic on the same seeds."""
        from ..policies import load_policy
        from ..policies.registry import policy_names

        baseline = "heuristic+" if "heuristic+" in policy_names() else "heuristic"

        n = n or self.cfg.eval_scenarios
        seeds = [base + k for k in range(n)]
        res: dict = {"per_setting": {}}
        scores, succ, tt, hscores = [], [], [], []
        for k, s in enumerate(self.source.settings):
            make = (lambda kk: (lambda seed: self.source.make(seed, kk)))(k)
            m = card_summary(evaluate_model(self.model, make, seeds))
            entry = {"graphppo": m}
            if with_baseline:
                key = (k, base, n)
                if key not in self._baseline:
                    self._baseline[key] = card_summary(evaluate_policy(load_policy(baseline), make, seeds))
                entry[baseline] = self._baseline[key]
                hscores.append(entry[baseline]["reward"] / max(s.trucks * s.stops, 1))
            res["per_setting"][s.name] = entry
            scores.append(m["reward"] / max(s.trucks * s.stops, 1))
            succ.append(m["success_pct"])
            tt.append(m["total_time_h"])
        res["score"] = statistics.fmean(scores)  # mean reward per delivery asked, over settings
        res["success_pct"] = statistics.fmean(succ)
        res["total_time_h"] = statistics.fmean(tt)
        if hscores:
            res["heuristic_score"] = statistics.fmean(hscores)
        return res

    # -------------------------------------------------------------- main loop
    def train(self, total_steps: int) -> TrainState:
        """Train until at least `total_steps` environment steps (see the module's note on the last
        rollout), validating and checkpointing on the way, on `threads` torch threads."""
        from .progress import TrainProgress

        torch.set_num_threads(self.threads)
        st = self.state
        with TrainProgress(total_steps, f"graphppo {self._label()}", st.step, self.quiet) as bar:
            self._train(total_steps, bar)
        return st

    def _train(self, total_steps: int, bar: Any) -> None:
        cfg, st = self.cfg, self.state
        next_eval = (st.step // cfg.eval_every + 1) * cfg.eval_every
        recent: list = []
        t_start = time.perf_counter()
        wall0 = st.wall_s
        while st.step < total_steps:
            t0 = time.perf_counter()
            buf, eps = self._collect(total_steps - st.step)
            t1 = time.perf_counter()
            stats = self._update(buf)
            t2 = time.perf_counter()
            st.step += len(buf)
            st.updates += 1
            st.wall_s = wall0 + (time.perf_counter() - t_start)
            recent = (recent + eps)[-200:]
            row = {"step": st.step, "wall_s": round(st.wall_s, 2), "episodes": st.episodes,
                   "steps_per_s": round(len(buf) / (t2 - t0), 1), "collect_s": round(t1 - t0, 3),
                   "update_s": round(t2 - t1, 3),
                   "train_reward": statistics.fmean(m.reward for m in eps) if eps else math.nan,
                   "train_success_pct": 100 * statistics.fmean(m.success for m in eps) if eps else math.nan,
                   **{k: round(v, 5) for k, v in stats.items()}}
            if st.step >= next_eval or st.step >= total_steps:
                val = self.validate()
                row.update({"val_score": val["score"], "val_success_pct": val["success_pct"],
                            "val_total_time_h": val["total_time_h"],
                            "val_heuristic_score": val.get("heuristic_score", math.nan)})
                if val["score"] > st.best_score:
                    st.best_score, st.best_step = val["score"], st.step
                    self.best_model = {k: v.clone() for k, v in self.model.state_dict().items()}
                next_eval = (st.step // cfg.eval_every + 1) * cfg.eval_every
                self.save()
            self._log(row)
            info = (f"reward {row['train_reward']:.0f} · success {row['train_success_pct']:.0f} % · "
                    f"{row['steps_per_s']:.0f} steps/s")
            bar.update(st.step, info + (f" · val {row['val_score']:.1f}" if "val_score" in row else ""))

    def _label(self) -> str:
        s = self.source.settings
        return s[0].name if len(s) == 1 else "+".join(x.name for x in s)

    def _log(self, row: dict) -> None:
        cols = ["step", "wall_s", "episodes", "steps_per_s", "collect_s", "update_s", "train_reward",
                "train_success_pct", "loss_pi", "loss_v", "entropy", "approx_kl", "clip_frac", "val_score",
                "val_success_pct", "val_total_time_h", "val_heuristic_score"]
        new = not self.log.exists()
        self.log.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log, "a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow({c: row.get(c, "") for c in cols})
        self.state.history.append({c: row.get(c) for c in ("step", "train_reward", "val_score") if c in row})
        self.state.history = self.state.history[-500:]

    def use_best(self) -> None:
        """Put the best validated weights into the model (what ships)."""
        if self.best_model is not None:
            self.model.load_state_dict(self.best_model)


def load_model(path: str | os.PathLike, best: bool = True) -> tuple[GraphActorCritic, dict]:
    """A trained GraphActorCritic from a checkpoint (its best validated weights by default)."""
    from ..errors import InstanceError

    data = load_checkpoint(path, method="graphppo", layout=dict(GRAPH_LAYOUT))
    try:
        net = NetConfig(**data.get("net", {}))
    except TypeError:
        raise InstanceError(path, "net", "unknown network configuration") from None
    for key, default in NetConfig().to_dict().items():  # a foreign or edited file: its values' kinds
        value = getattr(net, key)
        if isinstance(default, bool) and not isinstance(value, bool):
            raise InstanceError(path, f"net.{key}", f"must be true or false, not {value!r}")
        if not isinstance(default, bool) and (not isinstance(value, int) or isinstance(value, bool) or value < 0
                                              or (value == 0 and default > 0)):
            raise InstanceError(path, f"net.{key}", f"must be a whole number ≥ {1 if default > 0 else 0}, "
                                                    f"not {value!r}")
    model = GraphActorCritic(net)
    load_state(model, data["best_model"] if best and "best_model" in data else data["model"], path)
    model.eval()
    return model, data
