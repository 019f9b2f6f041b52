"""Tables from evaluation rows, in the paper's shapes; markdown, LaTeX or CSV.

- `metric_table`: mean ± std of every metric per method (the paper's 10T3S / 1T20S tables; success
  and SoC in %), with normalized reward and win ratio below.
- `settings_table`: per setting, normalized reward mean ± std with the success % in parentheses
  (the paper's fleet-scale table).
- Normalized reward, as the paper computes it: per scenario reward_m / reward_ref, then mean and
  std over the scenarios. Scenarios where the reference's reward is ≤ 0 are left out (the ratio has
  no meaning there); `n` says how many scenarios remain.
- Win ratio: the % of scenarios in which a method has the best reward of all methods compared
  (ties: every tied method wins). `pairwise_win_ratio`: % of scenarios where a method's reward is
  strictly higher than the reference's (the generalisation figure).
- Time, beside the reward (which +500 per delivery dominates): `time_gap` — per scenario
  100·(T_m − T_ref)/T_ref of the total time T, over the scenarios where both the method and the
  reference succeeded (a stranded truck's time stops early) — and `time_win_ratio`: the % of
  scenarios in which a method succeeded with the least total time among the methods that
  succeeded (ties within `TIME_TIE_H`: every tied method wins; a scenario no method succeeded in
  is won by none).

Standard deviations are sample standard deviations (ddof = 1), as in the paper's tables.
`report` compares methods only on the scenarios they all have (`shared_scenarios`): when their
scenario sets differ, it says how many each has and how many are shared; with none shared it
refuses. The normalized reward and the win ratios also pair scenarios method by method.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from .errors import InstanceError

# metric, label, scale, decimals
METRIC_ROWS: tuple[tuple[str, str, float, int], ...] = (
    ("reward", "Reward (-)", 1.0, 0),
    ("success", "Success rate (%)", 100.0, 1),
    ("soc_at_finish", "Avg. truck SoC at finish (%)", 100.0, 1),
    ("deliveries", "Total deliveries (-)", 1.0, 1),
    ("charging_sessions", "Total charging sessions (-)", 1.0, 1),
    ("charging_time_h", "Total charging time (h)", 1.0, 1),
    ("waiting_time_h", "Total waiting time (h)", 1.0, 1),
    ("routing_time_h", "Total routing time (h)", 1.0, 1),
    ("unloading_time_h", "Unloading time (h)", 1.0, 1),
    ("total_time_h", "Total time (h)", 1.0, 1),
    ("exec_time_s", "Exec. time (s)", 1.0, -3),  # negative: that many significant digits
)
TIE_TOL = 1e-9
TIME_TIE_H = 1e-6  # total times closer than this (hours) tie


@dataclass(frozen=True)
class Coverage:
    """The scenarios of one instance in the results: how many each method has, how many all share."""

    instance: str
    counts: tuple[tuple[str, int], ...]
    shared: int

    @property
    def equal(self) -> bool:
        """Every method has exactly the shared scenarios."""
        return all(n == self.shared for _, n in self.counts)

    def describe(self) -> str:
        """'milp 4, heuristic 8' (scenarios per method)."""
        return ", ".join(f"{m} {n}" for m, n in self.counts)


def shared_scenarios(df: Any) -> tuple[Any, list[Coverage]]:
    """The rows of the scenarios every method of an instance has, and per instance its coverage;
    InstanceError when the methods of an instance share no scenario."""
    import pandas as pd

    keep = []
    cover = []
    for inst in groups_of(df):
        block = df[df["instance"] == inst]
        sets = {m: set(block.loc[block["method"] == m, "scenario"]) for m in methods_of(block)}
        shared = set.intersection(*sets.values())
        cov = Coverage(inst, tuple((m, len(v)) for m, v in sets.items()), len(shared))
        if not shared:
            raise InstanceError("report", "scenarios", f"{inst}: the methods share no scenario, so none can be "
                                f"compared (scenarios per method: {cov.describe()})")
        cover.append(cov)
        keep.append(block[block["scenario"].isin(shared)])
    return (pd.concat(keep) if keep else df), cover


def methods_of(df: Any) -> list[str]:
    """Methods in the order they first appear in the rows."""
    return list(dict.fromkeys(df["method"]))


def groups_of(df: Any) -> list[str]:
    return list(dict.fromkeys(df["instance"]))


def default_reference(df: Any, reference: str | None = None) -> str:
    """The reference method: the one asked for, else `milp` when present, else the first method."""
    methods = methods_of(df)
    if reference is not None:
        if reference not in methods:
            raise InstanceError("--reference", "reference",
                                f"{reference!r} is not in the results (methods: {', '.join(methods)})")
        return reference
    return "milp" if "milp" in methods else methods[0]


def _paired(df: Any, methods: Sequence[str]) -> Any:
    """reward per (instance, scenario) × method, only scenarios every listed method finished."""
    wide = df[df["method"].isin(methods)].pivot_table(index=["instance", "scenario"], columns="method",
                                                       values="reward", aggfunc="first")
    return wide.dropna(subset=list(methods))[list(methods)]


def normalized_reward(df: Any, reference: str, methods: Sequence[str] | None = None) -> Any:
    """Per instance and method: mean, std, n of reward_m / reward_ref over paired scenarios."""
    import pandas as pd

    methods = list(methods or methods_of(df))
    if reference not in methods:
        methods.append(reference)
    wide = _paired(df, methods)
    out = []
    for inst, block in wide.groupby(level="instance", sort=False):
        ref = block[reference]
        keep = ref > 0
        for m in methods:
            r = (block[m][keep] / ref[keep]).astype(float)
            out.append({"instance": inst, "method": m, "mean": r.mean() if len(r) else math.nan,
                        "std": r.std(ddof=1) if len(r) > 1 else (0.0 if len(r) else math.nan), "n": int(len(r))})
    return pd.DataFrame(out, columns=["instance", "method", "mean", "std", "n"])


def win_ratio(df: Any, methods: Sequence[str] | None = None) -> Any:
    """Per instance and method: % of paired scenarios where its reward is the best (ties all win)."""
    import pandas as pd

    methods = list(methods or methods_of(df))
    wide = _paired(df, methods)
    out = []
    for inst, block in wide.groupby(level="instance", sort=False):
        best = block.max(axis=1)
        for m in methods:
            wins = (block[m] >= best - TIE_TOL).sum()
            out.append({"instance": inst, "method": m, "win_ratio": 100.0 * wins / len(block), "n": len(block)})
    return pd.DataFrame(out, columns=["instance", "method", "win_ratio", "n"])


def pairwise_win_ratio(df: Any, method: str, reference: str) -> Any:
    """Per instance: % of paired scenarios where `method`'s reward is strictly above `reference`'s."""
    import pandas as pd

    wide = _paired(df, [method, reference])
    out = []
    for inst, block in wide.groupby(level="instance", sort=False):
        out.append({"instance": inst, "win_ratio": 100.0 * (block[method] > block[reference] + TIE_TOL).mean(),
                    "n": len(block)})
    return pd.DataFrame(out, columns=["instance", "win_ratio", "n"])


def _paired_col(df: Any, methods: Sequence[str], col: str) -> Any:
    wide = df[df["method"].isin(methods)].pivot_table(index=["instance", "scenario"], columns="method",
                                                       values=col, aggfunc="first")
    return wide.dropna(subset=list(methods))[list(methods)]


def time_gap(df: Any, reference: str, methods: Sequence[str] | None = None) -> Any:
    """Per instance and method: mean, std, n of 100·(T_m − T_ref)/T_ref (total time) over the paired
    scenarios where both the method and the reference succeeded."""
    import pandas as pd

    methods = list(methods or methods_of(df))
    if reference not in methods:
        methods.append(reference)
    times = _paired_col(df, methods, "total_time_h")
    ok = _paired_col(df, methods, "success").reindex(times.index)
    out = []
    for inst, block in times.groupby(level="instance", sort=False):
        succ = ok.loc[block.index]
        ref = block[reference]
        for m in methods:
            keep = (succ[m] >= 1.0) & (succ[reference] >= 1.0) & (ref > 0)
            g = (100.0 * (block[m][keep] - ref[keep]) / ref[keep]).astype(float)
            out.append({"instance": inst, "method": m, "mean": g.mean() if len(g) else math.nan,
                        "std": g.std(ddof=1) if len(g) > 1 else (0.0 if len(g) else math.nan), "n": int(len(g))})
    return pd.DataFrame(out, columns=["instance", "method", "mean", "std", "n"])


def time_win_ratio(df: Any, methods: Sequence[str] | None = None) -> Any:
    """Per instance and method: % of paired scenarios where it succeeded with the least total time of
    the methods that succeeded (ties within TIME_TIE_H all win); `ties`: scenarios with a tied best,
    `none`: scenarios no method succeeded in."""
    import pandas as pd

    methods = list(methods or methods_of(df))
    times = _paired_col(df, methods, "total_time_h")
    ok = _paired_col(df, methods, "success").reindex(times.index) >= 1.0
    out = []
    for inst, block in times.groupby(level="instance", sort=False):
        succ = ok.loc[block.index]
        t = block.where(succ)
        best = t.min(axis=1)
        win = t.le(best + TIME_TIE_H, axis=0) & succ
        ties = int((win.sum(axis=1) > 1).sum())
        none = int((~succ.any(axis=1)).sum())
        for m in methods:
            out.append({"instance": inst, "method": m, "win_ratio": 100.0 * win[m].sum() / len(block),
                        "n": len(block), "ties": ties, "none": none})
    return pd.DataFrame(out, columns=["instance", "method", "win_ratio", "n", "ties", "none"])


def _reward_ties(df: Any, methods: Sequence[str]) -> int:
    """Scenarios in which more than one method has the best reward."""
    wide = _paired(df, methods)
    best = wide.max(axis=1)
    return int((wide.ge(best - TIE_TOL, axis=0).sum(axis=1) > 1).sum())


def metric_stats(df: Any) -> Any:
    """Tidy mean / std / n of every metric per (instance, method), in the metrics' own units."""
    import pandas as pd

    out = []
    for (inst, m), block in df.groupby(["instance", "method"], sort=False):
        for name, *_ in METRIC_ROWS:
            if name not in block:
                continue
            v = block[name].astype(float)
            out.append({"instance": inst, "method": m, "metric": name, "mean": v.mean(),
                        "std": v.std(ddof=1) if len(v) > 1 else 0.0, "n": len(v)})
    return pd.DataFrame(out, columns=["instance", "method", "metric", "mean", "std", "n"])


# ---------------------------------------------------------------------------- the paper's tables

def _pm(mean: float, std: float, decimals: int) -> tuple[str, str]:
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return ("–", "")
    if decimals < 0:
        return (f"{mean:.{-decimals}g}", f"{std:.{-decimals}g}")
    return (f"{mean:.{decimals}f}", f"{std:.{decimals}f}")


def metric_table(df: Any, instance: str, reference: str | None = None) -> tuple[list[str], list[list[Any]]]:
    """Header and rows of the detailed table of one instance: cells are (mean, std) strings."""
    block = df[df["instance"] == instance]
    methods = methods_of(block)
    ref = default_reference(block, reference if reference in methods else None)
    stats = metric_stats(block).set_index(["method", "metric"])
    rows: list[list[Any]] = []
    for name, label, scale, dec in METRIC_ROWS:
        if (methods[0], name) not in stats.index:
            continue
        rows.append([label] + [_pm(scale * stats.loc[(m, name), "mean"], scale * stats.loc[(m, name), "std"], dec)
                               for m in methods])
    norm = normalized_reward(block, ref, methods).set_index("method")
    rows.append([f"Normalized reward (vs {ref})"] + [_pm(norm.loc[m, "mean"], norm.loc[m, "std"], 3) for m in methods])
    wins = win_ratio(block, methods).set_index("method")
    rows.append(["Win ratio (%)"] + [(f"{wins.loc[m, 'win_ratio']:.1f}", "") for m in methods])
    if "total_time_h" in block and "success" in block:
        gap = time_gap(block, ref, methods).set_index("method")
        rows.append([f"Total time gap to {ref} (%)"] + [
            ("0.0", "") if m == ref else _pm(gap.loc[m, "mean"], gap.loc[m, "std"], 1) if gap.loc[m, "n"] > 1
            else (_pm(gap.loc[m, "mean"], 0.0, 1)[0], "") for m in methods])
        rows.append(["Scenarios in the time gap (-)"] + [(f"{gap.loc[m, 'n']:d}", "") if m != ref else ("–", "")
                                                    for m in methods])
        tw = time_win_ratio(block, methods).set_index("method")
        rows.append(["Time win ratio (%)"] + [(f"{tw.loc[m, 'win_ratio']:.1f}", "") for m in methods])
    return ["Metric", *methods], rows


def metric_notes(df: Any, instance: str, reference: str | None = None) -> list[str]:
    """The lines that explain the comparison rows of `metric_table` (ties, what is left out)."""
    block = df[df["instance"] == instance]
    methods = methods_of(block)
    ref = default_reference(block, reference if reference in methods else None)
    n = block["scenario"].nunique()
    r_ties = _reward_ties(block, methods)
    notes = [f"Win ratio: % of the {n} scenarios in which the method has the best reward; a tie (within "
             f"{TIE_TOL:g}) is a win for every tied method, so a row can sum past 100 % ({r_ties} tied)."]
    if "total_time_h" in block and "success" in block:
        tw = time_win_ratio(block, methods)
        ties, none = (int(tw["ties"].iloc[0]), int(tw["none"].iloc[0])) if len(tw) else (0, 0)
        notes.append(f"Total time gap to {ref}: per scenario 100·(T − T_{ref})/T_{ref}, mean ± std over the "
                     "scenarios where both succeeded (a stranded truck's time stops early, so other scenarios "
                     "are left out).")
        notes.append(f"Time win ratio: % of the {n} scenarios in which the method succeeded with the least total "
                     f"time among the methods that succeeded; a tie (within {TIME_TIE_H:g} h) is a win for every "
                     f"tied method ({ties} tied); a scenario no method succeeded in is won by none ({none}).")
    return notes


def settings_table(df: Any, reference: str | None = None) -> tuple[list[str], list[list[Any]]]:
    """Per instance: normalized reward mean ± std (success %) of every method."""
    methods = methods_of(df)
    ref = default_reference(df, reference)
    norm = normalized_reward(df, ref, methods).set_index(["instance", "method"])
    succ = df.groupby(["instance", "method"])["success"].mean() * 100.0
    rows = []
    for inst in groups_of(df):
        row: list[Any] = [inst]
        for m in methods:
            if (inst, m) not in norm.index or (inst, m) not in succ.index:
                row.append(("–", "", ""))
                continue
            mean, std = _pm(norm.loc[(inst, m), "mean"], norm.loc[(inst, m), "std"], 3)
            row.append((mean, std if m != ref else "", f"{succ.loc[(inst, m)]:.1f}"))
        rows.append(row)
    return ["Setting", *methods], rows


def win_table(df: Any, by_time: bool = False) -> tuple[list[str], list[list[Any]]]:
    """Per instance: every method's win ratio (on reward, or on total time with `by_time`)."""
    methods = methods_of(df)
    rows = []
    for inst in groups_of(df):
        block = df[df["instance"] == inst]
        here = methods_of(block)
        wins = (time_win_ratio if by_time else win_ratio)(block, here).set_index("method")
        rows.append([inst] + [(f"{wins.loc[m, 'win_ratio']:.1f}", "") if m in wins.index else ("–", "")
                              for m in methods])
    return ["Setting", *methods], rows


# ---------------------------------------------------------------------------- formatting

def _cell(c: Any, fmt: str) -> str:
    if isinstance(c, str):
        if fmt != "latex":
            return c
        for a, b in (("\\", r"\textbackslash{}"), ("_", r"\_"), ("%", r"\%"), ("&", r"\&"), ("#", r"\#"),
                     ("±", r"$\pm$"), ("–", "--"), ("·", r"$\cdot$"), ("−", "-")):
            c = c.replace(a, b)
        return c
    if c[0] == "–":
        return "--" if fmt == "latex" else "–"
    if len(c) == 3:  # (mean, std, success)
        mean, std, succ = c
        if fmt == "latex":
            return f"${mean}$" + (f" $\\pm$ ${std}$" if std else "") + (f" (${succ}$\\%)" if succ else "")
        return mean + (f" ± {std}" if std else "") + (f" ({succ} %)" if succ else "")
    mean, std = c
    if fmt == "latex":
        return f"${mean}$" + (f" $\\pm$ ${std}$" if std else "")
    return mean + (f" ± {std}" if std else "")


def render(header: list[str], rows: list[list[Any]], fmt: str = "markdown", caption: str = "",
           notes: Sequence[str] = ()) -> str:
    """One table as markdown or LaTeX (booktabs), with `notes` (lines that explain it) below."""
    cells = [[_cell(c, fmt) for c in r] for r in rows]
    if fmt == "latex":
        head = " & ".join(_cell(h, fmt) for h in header)
        body = "\n".join(" & ".join(r) + r" \\" for r in cells)
        cap = f"\\caption{{{_cell(caption, fmt)}}}\n" if caption else ""
        foot = "".join(f"\\par\\footnotesize {_cell(n, fmt)}\n" for n in notes)
        return (f"\\begin{{table}}\n\\centering\n{cap}\\begin{{tabular}}{{@{{}}l{'c' * (len(header) - 1)}@{{}}}}\n"
                f"\\toprule\n{head} \\\\\n\\midrule\n{body}\n\\bottomrule\n\\end{{tabular}}\n{foot}\\end{{table}}")
    widths = [max(len(str(x)) for x in col) for col in zip(header, *cells)]
    line = lambda r: "| " + " | ".join(str(x).ljust(w) for x, w in zip(r, widths)) + " |"  # noqa: E731
    sep = "|" + "|".join("-" * (w + 2) if k == 0 else "-" * (w + 1) + ":" for k, w in enumerate(widths)) + "|"
    out = [f"**{caption}**", ""] if caption else []
    foot = [""] + [f"- {n}" for n in notes] if notes else []
    return "\n".join(out + [line(header), sep] + [line(r) for r in cells] + foot)


def tidy(df: Any, reference: str | None = None, coverage: Sequence[Coverage] = ()) -> Any:
    """All figures of the report as one numeric long table (the CSV format); `coverage` adds the
    scenarios each method has in the results (statistic `scenarios_in_results`)."""
    import pandas as pd

    ref = default_reference(df, reference)
    st = metric_stats(df).rename(columns={"metric": "statistic"})
    norm = normalized_reward(df, ref).assign(statistic=f"normalized_reward_vs_{ref}")
    wins = win_ratio(df).rename(columns={"win_ratio": "mean"}).assign(statistic="win_ratio_pct", std=math.nan)
    parts = [st, norm, wins]
    if "total_time_h" in df and "success" in df:
        parts.append(time_gap(df, ref).assign(statistic=f"total_time_gap_pct_vs_{ref}"))
        parts.append(time_win_ratio(df).rename(columns={"win_ratio": "mean"})
                     .assign(statistic="time_win_ratio_pct", std=math.nan))
    cov = [{"instance": c.instance, "method": m, "statistic": "scenarios_in_results", "mean": float(n),
            "std": math.nan, "n": n} for c in coverage for m, n in c.counts]
    if cov:
        parts.append(pd.DataFrame(cov))
    return pd.concat(parts, ignore_index=True)[["instance", "method", "statistic", "mean", "std", "n"]]


def _caption(inst: str, cov: Coverage) -> str:
    n = cov.shared
    if cov.equal:
        return f"{inst}: mean ± std over {n} scenario{'s' * (n != 1)}"
    return (f"{inst}: mean ± std over the {n} scenario{'s' * (n != 1)} every method has (scenarios in the "
            f"results: {cov.describe()}; the others are left out)")


def report(df: Any, reference: str | None = None, fmt: str = "markdown") -> str:
    """The whole report: a detailed table per instance, and the settings and win-ratio tables when
    there are several instances; methods are compared on the scenarios they share only.
    fmt: markdown | latex | csv."""
    if fmt not in ("markdown", "latex", "csv"):
        raise InstanceError("--format", "format", f"{fmt!r} is not one of markdown, latex, csv")
    if df.empty:
        raise InstanceError("report", "rows", "the results hold no rows")
    ref = default_reference(df, reference)
    df, coverage = shared_scenarios(df)
    if fmt == "csv":
        return tidy(df, ref, coverage).to_csv(index=False, float_format="%.10g").rstrip("\n")
    parts = []
    for cov in coverage:
        header, rows = metric_table(df, cov.instance, ref)
        parts.append(render(header, rows, fmt, _caption(cov.instance, cov), metric_notes(df, cov.instance, ref)))
    if len(coverage) > 1:
        header, rows = settings_table(df, ref)
        parts.append(render(header, rows, fmt, f"Normalized reward vs {ref}, mean ± std (success %)"))
        header, rows = win_table(df)
        parts.append(render(header, rows, fmt, "Win ratio (% of scenarios with the best reward; ties: all win)"))
        if "total_time_h" in df and "success" in df:
            header, rows = win_table(df, by_time=True)
            parts.append(render(header, rows, fmt, "Time win ratio (% of scenarios succeeded in the least total "
                                                   "time; ties: all win)"))
    return "\n\n".join(parts)
