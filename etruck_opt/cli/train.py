"""`etruck train`: train GraphPPO (or the PPO / MaskPPO baselines) and write a checkpoint + card.

    etruck train --method graphppo --setting 10T3S [--network DIR] --steps N --seed K -o models/NAME.pt
                 [--resume] [--settings 1T3S,10T3S,...]
    etruck train --imitate --setting 10T3S --network DIR --need-charges 4 --steps N -o models/NAME.pt
                 [--expert-scenarios 200] [--expert milp|dp-replan] [--dagger-rounds R] [--plan-workers 2]
                 [--plan-cache DIR]

`--imitate` first learns from the port-aware MILP (`learn/bc_train.py`: plans, behaviour cloning,
optional DAgger), then fine-tunes with PPO for `--steps`.

After training, the shipped weights (GraphPPO: the best on the validation seeds) are evaluated on
`--test-scenarios` held-out scenarios (seeds 0..n−1, as `etruck simulate --seed 0`) beside the
fleet heuristic, and the figures go into the JSON card next to the checkpoint.

Training stops at the first whole rollout that reaches `--steps`: GraphPPO finishes the episode
each environment is in (the last rollout is sized to what is left), PPO / MaskPPO train whole SB3
rollouts of 2048 steps. The steps actually trained are printed and written in the card.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InstanceError
from ..learn.config import PPOConfig
from .args import nonneg_float, nonneg_int, output_path, positive_float, positive_int, seed_int, unit_float

if TYPE_CHECKING:
    from ..learn.held_out import HeldOutEvaluation
    from ..scenarios import Setting


# NetConfig's defaults (learn/graph_net.py imports torch, the parser must not); a test keeps them equal
NET_DEFAULTS = {"hidden": 48, "layers": 2, "need_charges": 0, "station_features": False, "tour_features": False,
                "view_trucks": 0}


def register(sub) -> None:
    """Add the `train` verb."""
    p = sub.add_parser("train", help="train a learned policy: graphppo | ppo | maskppo")
    p.add_argument("--method", choices=["graphppo", "ppo", "maskppo"], default="graphppo",
                   help="GraphPPO, or the SB3 baselines on the flat observation")
    p.add_argument("--setting", help="NTSS, e.g. 10T3S (1T20S implies flexible order)")
    p.add_argument("--settings", help="several settings, comma-separated: one mixed policy (graphppo)")
    p.add_argument("--mode", choices=["sequential", "flexible"], help="override the order mode")
    p.add_argument("--network", default="synthetic", help="synthetic[:SEED] | DIR (California format) | FILE")
    p.add_argument("--steps", type=positive_int, required=True,
                   help="total environment steps (decisions); training stops at the first whole rollout that "
                        "reaches them (graphppo: each environment finishes its episode; ppo/maskppo: rollouts "
                        "of 2048 steps), and says how many it took")
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the weights and of the training scenarios")
    p.add_argument("-o", "--output", type=output_path, required=True,
                   help="checkpoint path, e.g. models/graphppo-10T3S.pt")
    p.add_argument("--resume", action="store_true", help="continue the checkpoint at -o up to --steps")
    p.add_argument("--log", type=output_path, help="CSV of the training curve (default: beside the checkpoint)")
    p.add_argument("--test-scenarios", type=nonneg_int, default=100, help="held-out scenarios for the card (0: none)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--threads", type=positive_int, default=1, help="torch threads for training (evaluation uses one)")
    im = p.add_argument_group("imitation of the MILP before PPO (graphppo, one --setting; learn/bc_train.py)")
    im.add_argument("--imitate", action="store_true",
                    help="plan --expert-scenarios training scenarios with the port-aware MILP, clone its decisions, "
                         "optionally DAgger, then PPO fine-tuning for --steps")
    im.add_argument("--expert-scenarios", type=positive_int, default=200, help="training scenarios the MILP plans")
    im.add_argument("--planner-time-limit", type=positive_float, default=30.0, help="MILP seconds per scenario")
    im.add_argument("--bc-epochs", type=positive_int, default=50, help="behaviour-cloning epochs")
    im.add_argument("--expert", choices=["milp", "dp-replan"], default="milp",
                    help="milp: the MILP's plans followed (DAgger labels by milp-replan); dp-replan: the label-DP "
                         "re-planner drives the demonstrations and labels DAgger's states (no planning)")
    im.add_argument("--dagger-rounds", type=nonneg_int, default=0, help="DAgger rounds labelled by the re-planner")
    im.add_argument("--dagger-scenarios", type=positive_int, default=40, help="scenarios the network drives a round")
    im.add_argument("--plan-workers", type=positive_int, default=1, help="processes planning the scenarios")
    im.add_argument("--plan-cache", help="folder keeping the expert's plans between runs")
    c = PPOConfig
    g = p.add_argument_group("graphppo (a resumed run keeps its checkpoint's values)")
    g.add_argument("--envs", type=positive_int, default=c.n_envs, help="environments stepped together")
    g.add_argument("--rollout", type=positive_int, default=c.n_steps, help="decisions per environment per rollout")
    g.add_argument("--epochs", type=positive_int, default=c.epochs, help="PPO epochs per rollout")
    g.add_argument("--minibatch", type=positive_int, default=c.minibatch, help="decisions per gradient step")
    g.add_argument("--lr", type=positive_float, default=c.lr, help="Adam learning rate")
    g.add_argument("--gamma", type=unit_float, default=c.gamma, help="discount per decision")
    g.add_argument("--ent-coef", type=nonneg_float, default=c.ent_coef, help="entropy bonus")
    g.add_argument("--credit", choices=["truck", "fleet"], default=c.credit,
                   help="per-truck decision chains or the paper's fleet reward")
    g.add_argument("--hidden", type=positive_int, default=NET_DEFAULTS["hidden"], help="node embedding size")
    g.add_argument("--layers", type=positive_int, default=NET_DEFAULTS["layers"], help="message-passing layers")
    g.add_argument("--need-charges", type=nonneg_int, default=NET_DEFAULTS["need_charges"],
                   help="charge-to-need candidates (enough for the next 1..K deliveries and for the whole route) "
                        "beside the listed durations; 0: the paper's menu")
    g.add_argument("--station-features", action="store_true", default=NET_DEFAULTS["station_features"],
                   help="give each station action its detour (hours beyond driving straight on) and the wait "
                        "for a port expected on arrival")
    g.add_argument("--tour-features", action="store_true", default=NET_DEFAULTS["tour_features"],
                   help="give each delivery action of a flexible truck its tour regret (hours the rest of its "
                        "tour grows when that delivery comes next, against a reference tour)")
    g.add_argument("--view-trucks", type=nonneg_int, default=NET_DEFAULTS["view_trucks"],
                   help="trucks in the state graph: the deciding one and its nearest (0: all); a larger fleet "
                        "is then seen as one of this size, at a cost per decision that stays flat")
    g.add_argument("--eval-every", type=positive_int, default=c.eval_every,
                   help="steps between validations / checkpoints")
    g.add_argument("--eval-scenarios", type=nonneg_int, default=c.eval_scenarios,
                   help="validation scenarios per setting")
    p.set_defaults(run=run)


def _settings(args: argparse.Namespace) -> list[Setting]:
    from ..scenarios import Setting

    texts = [s for s in (args.settings or "").split(",") if s.strip()] or ([args.setting] if args.setting else [])
    if not texts:
        raise InstanceError("--setting", "setting", "give --setting NTSS or --settings A,B,...")
    return [Setting.parse(t, args.mode) for t in texts]


def run(args: argparse.Namespace) -> int:
    """Train, evaluate on the held-out scenarios, write the checkpoint and its card."""
    import torch

    if args.steps < 1:
        raise InstanceError("--steps", "steps", "must be ≥ 1")
    if args.threads < 1:
        raise InstanceError("--threads", "threads", "must be ≥ 1")
    torch.set_num_threads(args.threads)
    out = Path(args.output)
    if args.imitate:
        card_eval, trained, why = _imitate(args, out)
    elif args.method == "graphppo":
        card_eval, trained, why = _train_graphppo(args, out)
    else:
        card_eval, trained, why = _train_sb3(args, out)
    if trained != args.steps:
        sys.stderr.write(f"{args.method}: trained {trained} steps for --steps {args.steps} ({why})\n")
    if card_eval is not None:
        _print_eval(card_eval)
    return 0


def _imitate(args: argparse.Namespace, out: Path) -> tuple[HeldOutEvaluation | None, int, str]:
    from ..learn.bc_train import BCRecipe, imitate_then_finetune
    from ..learn.graph_net import NetConfig
    from ..learn.held_out import HeldOutEvaluation
    from ..learn.imitation import BCConfig

    if args.method != "graphppo" or args.resume or args.settings or not args.setting:
        raise InstanceError("--imitate", "imitate", "needs --method graphppo and one --setting, without --resume")
    from ..scenarios import ScenarioSource

    ScenarioSource(args.network, _settings(args))  # the network and setting are checked before any planning
    recipe = BCRecipe(setting=args.setting, network=args.network, train_scenarios=args.expert_scenarios,
                      planner_time_limit_s=args.planner_time_limit, seed=args.seed, dagger_rounds=args.dagger_rounds,
                      expert=args.expert, dagger_scenarios=args.dagger_scenarios,
                      bc=BCConfig(epochs=args.bc_epochs, minibatch=64, seed=args.seed),
                      net=NetConfig(hidden=args.hidden, layers=args.layers, need_charges=args.need_charges,
                                    station_features=args.station_features, tour_features=args.tour_features,
                                    view_trucks=args.view_trucks))
    log = None if args.quiet else (lambda line: sys.stderr.write(line + "\n"))
    card = imitate_then_finetune(recipe, out, args.steps, min(8192, args.steps // 4), workers=args.plan_workers,
                                 plan_cache=args.plan_cache,
                                 test_scenarios=args.test_scenarios, log=log)
    ev = card.get("evaluation")
    held = HeldOutEvaluation(ev["scenarios"], ev["per_setting"]) if ev else None
    return held, card["steps"], "each environment finished its episode"


def _train_graphppo(args: argparse.Namespace, out: Path) -> tuple[HeldOutEvaluation | None, int, str]:
    from dataclasses import replace

    from ..learn.graph_net import NetConfig
    from ..learn.graphppo import GraphPPOTrainer, PPOConfig
    from ..learn.held_out import evaluate_held_out
    from ..scenarios import ScenarioSource

    if args.resume and out.exists():
        tr = GraphPPOTrainer.resume(out, quiet=args.quiet, log=args.log, threads=args.threads)
    else:
        source = ScenarioSource(args.network, _settings(args))
        cfg = PPOConfig()
        over = {"n_envs": args.envs, "n_steps": args.rollout, "epochs": args.epochs, "minibatch": args.minibatch,
                "lr": args.lr, "gamma": args.gamma, "ent_coef": args.ent_coef, "credit": args.credit,
                "eval_every": args.eval_every, "eval_scenarios": args.eval_scenarios}
        cfg = replace(cfg, **{k: v for k, v in over.items() if v is not None})
        net = NetConfig()
        net = replace(net, **{k: v for k, v in {"hidden": args.hidden, "layers": args.layers,
                                   "need_charges": args.need_charges,
                                   "station_features": args.station_features,
                                   "tour_features": args.tour_features,
                                   "view_trucks": args.view_trucks}.items() if v is not None})
        tr = GraphPPOTrainer(source, args.seed, cfg, net, out, args.log, args.quiet, threads=args.threads)
    tr.train(args.steps)
    model_state = {k: v.clone() for k, v in tr.model.state_dict().items()}
    tr.use_best()
    ev = None
    if args.test_scenarios > 0:
        ev = evaluate_held_out("graphppo", tr.model, tr.source, args.test_scenarios)
    tr.model.load_state_dict(model_state)  # the checkpoint keeps the latest weights for resuming
    tr.save({"evaluation": ev.to_dict()} if ev is not None else None)
    why = ("each environment finished its episode" if tr.state.step > args.steps
           else "the checkpoint had trained that far already")
    return ev, tr.state.step, why


def _train_sb3(args: argparse.Namespace, out: Path) -> tuple[HeldOutEvaluation | None, int, str]:
    from ..learn.checkpoint import load_checkpoint, read_card, save_checkpoint
    from ..learn.held_out import evaluate_held_out
    from ..learn.policies import load_sb3
    from ..learn.sb3_baselines import train_sb3
    from ..scenarios import ScenarioSource

    source = ScenarioSource(args.network, _settings(args))
    info = train_sb3(args.method, source, args.steps, args.seed, out, args.resume, args.log, args.quiet,
                     threads=args.threads)
    ev = None
    if args.test_scenarios > 0:
        ev = evaluate_held_out(args.method, load_sb3(args.method, out), source, args.test_scenarios)
    s = source.settings[0]
    card = {"method": args.method, "file": out.name, "setting": s.name, "settings": [s.name], "mode": [s.mode],
            "trucks": [s.trucks], "stops": [s.stops], "general": False, "network": source.network_name,
            "steps": info.steps, "seed": args.seed, "wall_time_s": round(info.wall_s, 1),
            "layout": info.layout["version"], "flat_layout": info.layout, "hyperparameters": "SB3 defaults"}
    if ev is not None:
        card["evaluation"] = ev.to_dict()
    elif read_card(out):
        card["evaluation"] = read_card(out).get("evaluation", {})
    data = load_checkpoint(out, method=args.method)
    save_checkpoint(out, {k: v for k, v in data.items() if k not in ("format", "version")}, card)
    why = (f"SB3 trains whole rollouts of {info.rollout} steps" if info.steps > args.steps
           else "the checkpoint had trained that far already")
    return ev, info.steps, why


def _print_eval(ev: HeldOutEvaluation) -> None:
    w = sys.stderr.write
    w(f"test evaluation on {ev.scenarios} held-out scenarios (seeds {ev.seeds}):\n")
    w(f"{'setting':>8} {'policy':>10} {'reward':>16} {'success %':>9} {'total time h':>12}\n")
    for name, d in ev.per_setting.items():
        for pol in d:
            m = d[pol]
            w(f"{name:>8} {pol:>10} {m['reward']:>9.1f} ± {m['reward_std']:<6.1f}{m['success_pct']:>8.1f} "
              f"{m['total_time_h']:>12.1f}\n")
