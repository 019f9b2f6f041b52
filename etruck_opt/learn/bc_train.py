"""A GraphPPO checkpoint trained by behaviour cloning of the MILP (`imitation`), with its card and curve.

Recipe (`BCRecipe`): plan `train_scenarios` training scenarios (seeds TRAIN_SEED_BASE + k, disjoint
from validation and the card's test seeds) with the port-aware MILP, record the expert inside the
action set (`ActionSetFollower`), plus `noisy_passes` more passes over the same plans with charge
noise; or, with `expert` "dp-replan", let that closed-loop re-planner drive the scenarios (no
plans). Fit the GraphPPO network by cross-entropy; after every epoch run the greedy network on the
validation seeds (VALID_SEED_BASE + k) and keep the epoch with the highest success, then the
shortest total time. Then `dagger_rounds` DAgger rounds (`dagger`): the best network so far drives
fresh training seeds, a re-planner (`dagger_expert`) labels the states it reaches, the labels join
the data and `dagger_epochs` more epochs run (validated and kept the same way). The checkpoint is a
`graphppo` one (the same network and observation), so `graphppo:PATH` runs it; it holds no PPO
optimiser state, so `etruck train --resume` refuses it. `finetune_ppo` continues such weights with
PPO (a regular GraphPPO trainer checkpoint); `imitate_then_finetune` (`etruck train --imitate`) is
the whole recipe of a shipped checkpoint.
"""
from __future__ import annotations

import csv
import hashlib
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import torch

from ..errors import InstanceError
from ..plan import Plan
from ..scenarios import ScenarioSource, Setting
from ..sim.engine import Simulator
from ..sim.metrics import card_summary
from .checkpoint import save_checkpoint
from .config import PPOConfig
from .dagger import label_on_policy, replan_expert
from .graph_net import NetConfig
from .graph_obs import GRAPH_LAYOUT
from .graphppo import TRAIN_SEED_BASE, VALID_SEED_BASE, GraphPPOTrainer, evaluate_model
from .imitation import (
    ActionSetExpert,
    BCConfig,
    Demonstrations,
    behaviour_clone,
    collect_demonstrations,
    new_model,
    plan_scenario,
    record_episode,
)


@dataclass(frozen=True)
class BCRecipe:
    """What a behaviour-cloned checkpoint is made of."""

    setting: str = "10T3S"
    network: str = "synthetic"
    train_scenarios: int = 300
    noisy_passes: int = 0
    charge_noise: float = 0.2
    planner_time_limit_s: float = 30.0
    holdout: float = 0.1
    val_scenarios: int = 20
    seed: int = 0
    dagger_rounds: int = 0          # DAgger rounds after cloning (`dagger`), each on fresh training seeds
    dagger_scenarios: int = 40      # scenarios the network drives per round
    dagger_beta: float = 0.5        # probability of executing the expert's action, halved each round
    dagger_epochs: int = 5          # cloning epochs on the grown data set per round
    expert_time_limit_s: float = 10.0  # milp-replan's limit per re-solve
    # "milp": the MILP's plans followed, DAgger labelled by milp-replan; "dp-replan": that closed-loop
    # re-planner drives the demonstrations and labels DAgger's states (no plans)
    expert: str = "milp"
    bc: BCConfig = field(default_factory=BCConfig)
    net: NetConfig = field(default_factory=NetConfig)


@dataclass
class BCResult:
    """The trained model's weights and its training record."""

    state: dict
    best_epoch: int
    rows: list[dict]
    decisions: int
    samples: int
    wall_s: float


EXPERTS = ("milp", "dp-replan")


def dagger_expert(recipe: BCRecipe) -> str:
    """The re-planner that labels the recipe's DAgger states: milp-replan for the MILP's plans, else
    the recipe's own closed-loop expert."""
    return "milp-replan" if recipe.expert == "milp" else recipe.expert


def _better(m: dict, best: dict | None) -> bool:
    if best is None:
        return True
    return (m["success_pct"], -m["total_time_h"]) > (best["success_pct"], -best["total_time_h"])


def _plan_one(job: tuple[str, str, int, float, str | None]) -> tuple[int, Plan]:
    """Plan training seed `seed` (a worker process); with a cache folder, read or write its plan."""
    network, setting, seed, limit, cache = job
    # the file name carries what made the plan, so that a cache is never read for another planner
    made_by = hashlib.sha1(f"{Path(network).resolve() if Path(network).exists() else network}|{limit!r}".encode())
    path = Path(cache) / f"{setting}-{seed}-{made_by.hexdigest()[:12]}.json" if cache else None
    if path is not None and path.exists():
        return seed, Plan.load(path)
    plan = plan_scenario(ScenarioSource(network, [Setting.parse(setting)]).make(seed), {"time_limit": limit})
    if path is not None:
        plan.save(path)
    return seed, plan


def plan_training_seeds(recipe: BCRecipe, workers: int = 1, cache: str | os.PathLike | None = None) -> dict[int, Plan]:
    """The expert's plans of the recipe's training seeds, planned by `workers` processes; a cache
    folder keeps them by setting, seed, network and planner time limit."""
    seeds = [TRAIN_SEED_BASE + k for k in range(recipe.train_scenarios)]
    if cache is not None:
        try:
            Path(cache).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InstanceError(cache, "plan-cache", f"cannot be used as the plans' folder ({exc.strerror})") from None
    jobs = [(recipe.network, recipe.setting, s, recipe.planner_time_limit_s, str(cache) if cache else None)
            for s in seeds]
    if workers <= 1:
        return dict(map(_plan_one, jobs))
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(workers) as pool:
        return dict(pool.imap_unordered(_plan_one, jobs))


def train_bc(recipe: BCRecipe, demos: Demonstrations | None = None,
             log: Callable[[str], None] | None = None,
             plans: dict[int, Plan] | None = None) -> tuple[BCResult, ScenarioSource]:
    """Collect (unless `demos` is given; planning the seeds not in `plans`), clone, validate per
    epoch; the best epoch's weights."""
    t0 = time.perf_counter()
    torch.manual_seed(recipe.seed)
    source = ScenarioSource(recipe.network, [Setting.parse(recipe.setting)])

    def make(s: int):
        return source.make(s)

    if recipe.expert not in EXPERTS:
        raise ValueError(f"unknown expert {recipe.expert!r} (one of {', '.join(EXPERTS)})")
    if demos is None and recipe.expert != "milp":
        demos = Demonstrations()
        for s in range(TRAIN_SEED_BASE, TRAIN_SEED_BASE + recipe.train_scenarios):
            expert = ActionSetExpert(replan_expert(recipe.expert, s), recipe.net.need_charges)
            record_episode(Simulator(make(s)), expert, s, out=demos, net=recipe.net)
    if demos is None:
        seeds = [TRAIN_SEED_BASE + k for k in range(recipe.train_scenarios)]
        planner = {"time_limit": recipe.planner_time_limit_s}
        plans = dict(plans or {})
        demos = collect_demonstrations(make, seeds, planner, plans=plans, net=recipe.net)
        for _ in range(recipe.noisy_passes):
            demos.extend(collect_demonstrations(make, seeds, planner, plans=plans, charge_noise=recipe.charge_noise,
                                                net=recipe.net))
    train, val = demos.split(recipe.holdout, seed=recipe.seed)
    model = new_model(recipe.seed, recipe.net)
    opt = torch.optim.Adam(model.parameters(), lr=recipe.bc.lr, weight_decay=recipe.bc.weight_decay)
    val_seeds = [VALID_SEED_BASE + k for k in range(recipe.val_scenarios)]
    rows: list[dict] = []
    best: list = [None, None, 0]  # validation figures, weights, epoch
    one = BCConfig(**{**asdict(recipe.bc), "epochs": 1})

    def epoch(ep: int, stage: str) -> None:
        hist = behaviour_clone(model, train, BCConfig(**{**asdict(one), "seed": recipe.bc.seed + ep}), val=val, opt=opt)
        m = card_summary(evaluate_model(model, make, val_seeds))
        row = {"epoch": ep + 1, "stage": stage, "samples": len(train), "wall_s": round(time.perf_counter() - t0, 1),
               "train_loss": hist.train_loss[-1], "val_loss": hist.val_loss[-1] if hist.val_loss else math.nan,
               "val_agreement": hist.val_agreement[-1] if hist.val_agreement else math.nan,
               "val_success_pct": m["success_pct"], "val_total_time_h": m["total_time_h"],
               "val_charging_time_h": m["charging_time_h"]}
        rows.append(row)
        if log is not None:
            log(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()))
        if _better(m, best[0]):
            best[:] = [m, {k: v.clone() for k, v in model.state_dict().items()}, ep + 1]

    for ep in range(recipe.bc.epochs):
        epoch(ep, "bc")
    ep = recipe.bc.epochs
    for r in range(recipe.dagger_rounds):
        # the best network so far drives; the expert's labels of the states it reaches join the data
        driver = new_model(recipe.seed, recipe.net)
        driver.load_state_dict(best[1])
        lo = TRAIN_SEED_BASE + recipe.train_scenarios + r * recipe.dagger_scenarios
        beta = recipe.dagger_beta * 0.5 ** r
        got = label_on_policy(driver, make, range(lo, lo + recipe.dagger_scenarios), beta,
                              recipe.expert_time_limit_s, seed=recipe.seed + r, expert=dagger_expert(recipe))
        train.extend(got)
        demos.stats.decisions += got.stats.decisions
        for _ in range(recipe.dagger_epochs):
            epoch(ep, f"dagger{r + 1}")
            ep += 1
    return BCResult(best[1], best[2], rows, demos.stats.decisions, len(train) + len(val),
                    time.perf_counter() - t0), source


def save_bc_checkpoint(path: str | os.PathLike, recipe: BCRecipe, result: BCResult, source: ScenarioSource,
                       test_scenarios: int = 100, extra_wall_s: float = 0.0) -> dict:
    """Write the checkpoint, its card (GraphPPO card fields, the recipe, the held-out figures of
    `evaluate_held_out` on seeds 0..test_scenarios−1) and the per-epoch curve (CSV); the card."""
    from .held_out import evaluate_held_out

    path = Path(path)
    model = new_model(recipe.seed, recipe.net)
    model.load_state_dict(result.state)
    payload = {"method": "graphppo", "layout": dict(GRAPH_LAYOUT), "net": recipe.net.to_dict(),
               "model": result.state, "best_model": result.state,
               "bc": {"recipe": _recipe_dict(recipe), "best_epoch": result.best_epoch}}
    s = source.settings[0]
    card = {
        "method": "graphppo", "file": path.name, "setting": s.name, "settings": [s.name], "mode": [s.mode],
        "trucks": [s.trucks], "stops": [s.stops], "general": False, "network": source.network_name,
        "steps": result.decisions, "episodes": None, "updates": None, "seed": recipe.seed,
        "wall_time_s": round(result.wall_s + extra_wall_s, 1), "best_validation_step": None,
        "layout": GRAPH_LAYOUT["version"], "net": recipe.net.to_dict(),
        "training": training_text(recipe, 0),
        "recipe": {**_recipe_dict(recipe), "samples": result.samples, "best_epoch": result.best_epoch},
        "torch": torch.__version__,
    }
    if test_scenarios:
        model.eval()
        card["evaluation"] = evaluate_held_out("graphppo", model, source, test_scenarios).to_dict()
    save_checkpoint(path, payload, card)
    with open(path.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(result.rows[0]))
        w.writeheader()
        w.writerows(result.rows)
    return card


FINETUNE = PPOConfig(n_envs=32, n_steps=64, lr=1e-4, ent_coef=0.001, eval_every=10_000, eval_scenarios=20)


def finetune_ppo(state: dict, source: ScenarioSource, out: str | os.PathLike, warmup_steps: int, total_steps: int,
                 cfg: PPOConfig = FINETUNE, seed: int = 1, net: NetConfig | None = None) -> GraphPPOTrainer:
    """PPO on the paper's reward from behaviour-cloned weights `state`: the critic alone learns for
    `warmup_steps` (the actor frozen, so that an untrained critic's advantages cannot undo the
    cloning), then everything up to `total_steps`. The BC weights are the first "best" (validated
    before any update); the trainer's checkpoint at `out` keeps the best validated weights."""
    tr = GraphPPOTrainer(source, seed=seed, cfg=cfg, net=net, out=out, quiet=True)
    tr.model.load_state_dict(state)
    tr.state.best_score = tr.validate()["score"]
    tr.best_model = {k: v.clone() for k, v in tr.model.state_dict().items()}
    for name, p in tr.model.named_parameters():
        p.requires_grad_(name.startswith("critic"))
    tr.train(warmup_steps)
    for p in tr.model.parameters():
        p.requires_grad_(True)
    tr.train(total_steps)
    tr.use_best()
    return tr


def _recipe_dict(recipe: BCRecipe) -> dict:
    d = asdict(recipe)
    d["bc"] = asdict(recipe.bc)
    d["net"] = recipe.net.to_dict()
    return d


def training_text(recipe: BCRecipe, warmup_steps: int) -> str:
    """The card's one-line account of how the weights were made."""
    menu = (f"the menu with {recipe.net.need_charges} charge-to-need candidates (etruck_opt.learn.charge_menu)"
            if recipe.net.need_charges > 0 else "the action set")
    expert = ("the port-aware MILP followed" if recipe.expert == "milp"
              else f"the closed-loop {recipe.expert} re-planner (etruck_opt.policies) mapped")
    text = f"behaviour cloning of {expert} inside {menu} (etruck_opt.learn.imitation, bc_train)"
    if recipe.net.station_features:
        text += ", with the station features (a station's detour and expected wait, etruck_opt.learn.graph_obs)"
    if recipe.net.tour_features:
        text += ", with the tour feature (a delivery's regret against a reference tour, etruck_opt.learn.graph_obs)"
    if recipe.dagger_rounds:
        text += (f", then {recipe.dagger_rounds} DAgger rounds of {recipe.dagger_scenarios} scenarios labelled by "
                 f"{dagger_expert(recipe)} (etruck_opt.learn.dagger)")
    if warmup_steps:
        text += (", then PPO fine-tuning on the paper's reward (critic warm-up with the actor frozen for the first "
                 f"{warmup_steps} steps)")
    return text


def imitate_then_finetune(recipe: BCRecipe, out: str | os.PathLike, finetune_steps: int, warmup_steps: int = 8192,
                          workers: int = 1, plan_cache: str | os.PathLike | None = None, test_scenarios: int = 100,
                          log: Callable[[str], None] | None = None) -> dict:
    """The whole recipe of a shipped imitation checkpoint: plan the training seeds, clone, PPO
    fine-tuning, held-out evaluation; writes the trainer checkpoint at `out` and returns its card."""
    from .held_out import evaluate_held_out

    t0 = time.perf_counter()
    plans = plan_training_seeds(recipe, workers, plan_cache) if recipe.expert == "milp" else {}
    collect_s = time.perf_counter() - t0
    result, source = train_bc(recipe, log=log, plans=plans)
    tr = finetune_ppo(result.state, source, out, warmup_steps if finetune_steps > 0 else 0, finetune_steps,
                      net=recipe.net)
    wall = time.perf_counter() - t0
    card_extra = {
        "wall_time_s": round(wall, 1),
        "training": training_text(recipe, warmup_steps if finetune_steps > 0 else 0),
        "bc_stage": {**_recipe_dict(recipe), "samples": result.samples, "best_epoch": result.best_epoch,
                     "expert_decisions": result.decisions, "plan_workers": workers,
                     "collect_wall_s": round(collect_s, 1), "bc_wall_s": round(result.wall_s, 1),
                     "bc_curve": result.rows},
        "ppo_stage_wall_s": round(tr.state.wall_s, 1),
    }
    if test_scenarios > 0:
        card_extra["evaluation"] = evaluate_held_out("graphppo", tr.model, source, test_scenarios).to_dict()
    tr.save(card_extra)
    return tr.card(card_extra)
