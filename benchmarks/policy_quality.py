"""Learned policies against the MILP on fresh scenarios (issue 17): total time ratio, success,
charging, SoC at finish, time per decision, with the targets and MET / NOT MET.

Per setting (California by default), every shipped learned policy that fits it (graphppo checkpoints of
models/ for the setting's network and order mode; ppo / maskppo ones whose card lists the setting)
and the MILP (`milp`: port-aware; on a flexible setting such as 1T20S the flexible model) run on
the same N scenarios through `etruck_opt.evaluate` (common random numbers, noise on). The seeds
start at --seed (default 50,000,000): disjoint from the tables and cards (0 … n−1), GraphPPO's
validation (100,000,000 + k) and its training draws (≥ 1,000,000,000).

Ratio = policy total time / MILP total time, per scenario (columns: mean, median, max over all
scenarios); a policy meets the time target when the mean ratio over the scenarios it completed (a
failed truck drives less, which would flatter the ratio) is at most the target.

With --diagnose, two more experts run: the MILP plan followed inside the discrete action set
(`ActionSetMilp`: charges rounded up to the listed durations, drives to unoffered nodes replaced by
an offered one), and the same with the charge-to-need candidates on the menu (`need_charges=4`, the
menu of GraphPPO checkpoints trained with them); per-method decision counts are printed.

    python benchmarks/policy_quality.py [--settings 10T3S,1T20S] [--scenarios 10] [--seed 50000000]
        [--policies SPEC,...] [--milp-time-limit 60] [--diagnose] [--network DIR] [--rows FILE.csv]
        [--milp-rows FILE-SETTING.csv]
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
CALIFORNIA = ROOT.parent / "shared" / "data" / "california"
FRESH_SEED = 50_000_000
TIME_TARGET = {"10T3S": 1.03, "1T20S": 1.10}  # other T3S settings: FLEET_TARGET
FLEET_TARGET = 1.05
SUCCESS_TARGET = {"1T20S": 98.0}  # others: 99 %
DEFAULT_SUCCESS = 99.0
DECISION_MS_TARGET = 2.0


class ActionSetMilp:
    """The MILP's plan followed inside the discrete action set (a user policy for `evaluate`):
    planned in `reset` from the simulator's instance, then `ActionSetFollower`."""

    name = "milp-actionset"

    def __init__(self, time_limit: float = 60.0, need_charges: int = 0):
        self.time_limit = float(time_limit)
        self.need_charges = int(need_charges)
        self.follower: Any = None

    def reset(self, sim: Any, seed: int) -> None:
        """Plan the episode's instance with the port-aware MILP."""
        from etruck_opt.learn.imitation import ActionSetFollower, plan_scenario

        plan = plan_scenario(sim.instance, {"time_limit": self.time_limit, "seed": int(seed)})
        self.follower = ActionSetFollower(plan, self.need_charges)
        self.follower.reset(sim, seed)

    def act(self, decision: Any) -> int:
        """The plan's action, mapped into the action set."""
        return self.follower.act(decision)

    @property
    def last_stats(self) -> dict:
        """The rounding statistics of the episode (columns of the evaluation row)."""
        st = self.follower.stats
        return {"rounded_charges": st.rounded_charges, "rounding_h": st.rounding_h,
                "off_menu_drives": st.off_menu_drives}


class Profile:
    """Counts of one policy's decisions by kind over episodes (the --diagnose breakdown)."""

    def __init__(self, policy: Any):
        self.policy = policy
        self.name = getattr(policy, "name", "policy")
        self.kinds = [0, 0, 0, 0]  # drive to charger, to delivery, to end, charge
        self.charge_h: list[float] = []
        self.soc_at_charge: list[float] = []
        self.pass_through = 0  # arrivals at a charger left without charging
        self._at_charger: dict[int, bool] = {}

    def reset(self, sim: Any, seed: int) -> None:
        """Reset the wrapped policy."""
        self.policy.reset(sim, seed)
        self._at_charger = {}

    def act(self, decision: Any) -> Any:
        """The wrapped policy's action, counted."""
        a = self.policy.act(decision)
        sim, i = decision.sim, decision.truck
        sp = sim.space
        if isinstance(a, tuple):
            kind = 3 if a[0] == "charge" else (0 if sim.charger_at[a[1]] >= 0 else 1)
        else:
            kind = sp.kind(a)
        if self._at_charger.pop(i, False) and kind != 3:
            self.pass_through += 1
        self.kinds[kind] += 1
        if kind == 0:
            self._at_charger[i] = True
        if kind == 3:
            self.charge_h.append(float(a[1]) if isinstance(a, tuple) else sp.durations[a - sp.charge0])
            self.soc_at_charge.append(sim.energy[i] / sim.cap[i])
        return a

    def line(self, episodes: int) -> str:
        """One summary line, per episode."""
        k = [x / episodes for x in self.kinds]
        mean_h = statistics.fmean(self.charge_h) if self.charge_h else math.nan
        soc = statistics.fmean(self.soc_at_charge) if self.soc_at_charge else math.nan
        return (f"per episode: {k[1]:.1f} to deliveries, {k[0]:.1f} to chargers ({self.pass_through / episodes:.1f} "
                f"left without charging), {k[2]:.1f} to the end, {k[3]:.1f} charges of {mean_h:.2f} h on average "
                f"(commanded), SoC when charging starts {soc:.3f}")


def profile(setting: Any, network: str, specs: list[str], seeds: list[int]) -> None:
    """Print the decision breakdown of each spec (and the action-set MILP) on `seeds`."""
    from etruck_opt.policies import load_policy
    from etruck_opt.scenarios import ScenarioSource
    from etruck_opt.sim.engine import Simulator
    from etruck_opt.sim.runner import run_episode

    src = ScenarioSource(network, [setting])
    for spec in specs:
        prof = None
        for s in seeds:
            inst = src.make(s)
            pol = ActionSetMilp() if spec == "milp-actionset" else load_policy(spec, inst, s)
            if prof is None:
                prof = Profile(pol)
            prof.policy = pol
            run_episode(Simulator(inst), prof, s)
        print(f"  {short(spec):<32}{prof.line(len(seeds))}")


def learned_specs(setting: Any, network: str) -> list[str]:
    """Policy specs of the shipped checkpoints that fit `setting` on `network` (by their cards)."""
    from etruck_opt.learn.policies import models_dir

    out = []
    for p in sorted(models_dir().glob("*.pt")):
        try:
            card = json.loads(p.with_suffix(".json").read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if card.get("network") != network or setting.mode not in card.get("mode", []):
            continue
        method = card.get("method")
        if method == "graphppo" or (method in ("ppo", "maskppo") and setting.name in card.get("settings", [])):
            out.append(f"{method}:{p}")
    return out


def short(spec: str) -> str:
    """'graphppo:/x/models/graphppo-10T3S-california.pt' → 'graphppo-10T3S-california'."""
    name, _, arg = spec.partition(":")
    if arg.endswith(".pt"):
        return Path(arg).stem
    if name.endswith(".py"):
        cls, _, opts = arg.partition(":")
        return cls + ("+need" if "need_charges=" in opts else "")
    return spec


def milp_rows(path: str, setting: str, milp: str, df: Any) -> Any:
    """The MILP's rows of an earlier `--rows` CSV, for exactly the scenarios of `df` on the same
    setting and network (so that policies are compared with the MILP without solving it again)."""
    import pandas as pd

    try:
        old = pd.read_csv(path)
        mine = old[(old.method == milp) & (old.instance == df.instance.iloc[0])]
    except (OSError, ValueError, KeyError, AttributeError) as exc:
        print(f"{path}: rows: not a --rows CSV of this benchmark ({type(exc).__name__})", file=sys.stderr)
        raise SystemExit(2) from None
    want = set(df.scenario.astype(int))
    if set(mine.scenario.astype(int)) != want:
        print(f"{path}: method: no {milp!r} rows of {setting} for exactly scenarios {min(want)}..{max(want)} "
              "(give the --rows file of a run with the same settings)", file=sys.stderr)
        raise SystemExit(2)
    return mine


def time_target(setting: str) -> float:
    """The total-time ratio target of a setting."""
    return TIME_TARGET.get(setting, FLEET_TARGET)


def main(argv: list[str] | None = None) -> int:
    """Run the comparison and print it."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", default="10T3S,1T20S")
    ap.add_argument("--scenarios", type=int, default=10)
    ap.add_argument("--seed", type=int, default=FRESH_SEED)
    ap.add_argument("--policies", default="", help="comma-separated specs instead of the shipped checkpoints")
    ap.add_argument("--milp-time-limit", type=float, default=60.0)
    ap.add_argument("--network", default=str(CALIFORNIA))
    ap.add_argument("--diagnose", action="store_true")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--milp-rows", help="the MILP's rows from an earlier --rows CSV of the same setting, "
                                        "seeds and --milp-time-limit, instead of solving again")
    ap.add_argument("--rows", help="CSV of every evaluation row (one per method and scenario), per setting: ROWS with "
                                   "the setting's name before the suffix")
    args = ap.parse_args(argv)
    if not Path(args.network).exists():
        print(f"network {args.network} not found", file=sys.stderr)
        return 2
    if args.milp_rows and not Path(args.milp_rows).is_file():
        print(f"{args.milp_rows}: --milp-rows: not a file", file=sys.stderr)
        return 2
    import pandas as pd

    from etruck_opt.evaluate import evaluate
    from etruck_opt.scenarios import Setting, network_name

    net_name = network_name(str(Path(args.network).resolve()))
    print(f"network {net_name}; scenarios {args.seed}..{args.seed + args.scenarios - 1} (fresh); noise on; "
          f"timings measured on this machine (shared CPU)")
    all_met = True
    for name in [s.strip() for s in args.settings.split(",") if s.strip()]:
        setting = Setting.parse(name)
        milp = f"milp:time_limit={args.milp_time_limit:g}"
        learned = [p.strip() for p in args.policies.split(",") if p.strip()] or learned_specs(setting, net_name)
        extra = []
        if args.diagnose:
            spec = f"{Path(__file__).resolve()}:ActionSetMilp:time_limit={args.milp_time_limit:g}"
            extra = [spec, f"{spec},need_charges=4"]
        methods = [*extra, *learned] if args.milp_rows else [milp, *extra, *learned]
        df = evaluate([name], methods, scenarios=args.scenarios, seed=args.seed,
                      network=args.network, workers=args.workers, progress=False)
        if args.milp_rows:
            df = pd.concat([milp_rows(args.milp_rows, name, milp, df), df], ignore_index=True)
        if args.rows:
            rows_path = Path(args.rows)
            from etruck_opt.util import atomic_write_text

            atomic_write_text(rows_path.with_name(f"{rows_path.stem}-{name}{rows_path.suffix or '.csv'}"),
                              df.to_csv(index=False))
        base = df[df.method == milp].set_index("scenario")["total_time_h"]
        target, succ_target = time_target(name), SUCCESS_TARGET.get(name, DEFAULT_SUCCESS)
        print(f"\n{name} ({setting.mode}), {args.scenarios} scenarios; targets: ratio ≤ {target:.2f} × milp, "
              f"success ≥ {succ_target:g} %, ≤ {DECISION_MS_TARGET:g} ms/decision")
        head = (f"{'method':<34}{'success %':>10}{'total h':>10}{'ratio':>8}{'r med':>8}{'r max':>8}"
                f"{'charge h':>10}{'sessions':>9}{'wait h':>8}{'route h':>9}{'SoC end':>8}{'ms/dec':>8}")
        print(head)
        for method in [milp, *extra, *learned]:
            rows = df[df.method == method].set_index("scenario")
            ratios = (rows["total_time_h"] / base.reindex(rows.index)).tolist()
            ms = statistics.fmean((rows["decide_time_s"] / rows["steps"].clip(lower=1)).tolist()) * 1e3
            r_mean = statistics.fmean(ratios)
            succ = 100.0 * rows["success"].mean()
            print(f"{short(method):<34}{succ:>10.1f}{rows['total_time_h'].mean():>10.2f}{r_mean:>8.3f}"
                  f"{statistics.median(ratios):>8.3f}{max(ratios):>8.3f}{rows['charging_time_h'].mean():>10.2f}"
                  f"{rows['charging_sessions'].mean():>9.2f}{rows['waiting_time_h'].mean():>8.2f}"
                  f"{rows['routing_time_h'].mean():>9.2f}{rows['soc_at_finish'].mean():>8.3f}{ms:>8.3f}")
            if args.diagnose and "rounded_charges" in rows and rows["rounded_charges"].notna().all():
                print(f"{'':<34}rounded charges {rows['rounded_charges'].mean():.2f}/episode, +"
                      f"{rows['rounding_h'].mean():.2f} h commanded, off-menu drives "
                      f"{rows['off_menu_drives'].mean():.2f}/episode")
            if method in learned:
                # a failed truck drives less: the time target is judged on the scenarios the policy completed
                ok_ratios = [r for r, ok in zip(ratios, rows["success"].astype(bool)) if ok]
                r_ok = statistics.fmean(ok_ratios) if ok_ratios else math.inf
                checks = [("time", r_ok <= target, f"ratio {r_ok:.3f} vs ≤ {target:.2f} "
                                                   f"(on the {len(ok_ratios)} of {len(ratios)} scenarios completed)"),
                          ("success", succ >= succ_target, f"{succ:.1f} % vs ≥ {succ_target:g} %"),
                          ("speed", ms <= DECISION_MS_TARGET, f"{ms:.2f} ms vs ≤ {DECISION_MS_TARGET:g} ms")]
                for what, ok, text in checks:
                    all_met &= ok
                    print(f"{'':<34}{what:<8} {'MET' if ok else 'NOT MET':<8} {text}")
        if args.diagnose:
            print("decisions (same scenarios, first 5):")
            profile(setting, args.network, [milp, "milp-actionset", *learned[:1]],
                    list(range(args.seed, args.seed + min(5, args.scenarios))))
        if not math.isfinite(base.mean()):
            print("  (the MILP gave no finite total time on some scenario)")
    print(f"\nall targets {'MET' if all_met else 'NOT MET'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
