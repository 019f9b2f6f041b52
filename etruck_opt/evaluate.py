"""Every method on the same scenarios (common random numbers) → one row per (instance, scenario, method).

A *source* is a paper setting (`"10T3S"`: a fresh instance drawn per scenario with the paper's
generator, seed = scenario seed) or an instance (a file, a glob of files, or an `Instance`). Scenario
s of a run uses the seed `seed + s`, identical for every method. Methods are policy specs resolved by
`load_policy` (registered names, `name:ARG`, `file.py:Class`), so every policy registered anywhere is
evaluated without changes here. Each (scenario, method) gets a freshly built policy and simulator, so
a row does not depend on which other rows ran before it, in which process, or on which backend.

Rows hold every metric of `EpisodeMetrics.row()`, the policy's own stats (`plan_deviations`; the
entries of its `last_stats` dict when it has one, e.g. `gap`, `status`) and timings:
`exec_time_s` = all time spent in the method (building the policy, `reset`, every `act`; a planner
that solves in its constructor or in `reset` is charged for it), split into `setup_time_s` and
`decide_time_s`, and `wall_time_s` (the whole episode, simulation included).

With `output=`, the table is a parquet file rewritten atomically every few rows; a run started again
with the same output skips the rows already there (it may add scenarios, methods or sources).
Every row carries a `fingerprint` of what produced it (`Provenance`: the source's content — the
instance's content hash, or the setting, mode and network content —, the method spec and the
content of the files it names, the scenario seed, the run seed, noise on/off, the package
version), and the file's metadata says what each part was. A resume skips only rows whose
fingerprint matches; an output whose rows were made otherwise (another --seed, an edited
instance file, a parquet etruck did not write, …) is refused with an InstanceError naming what
changed, before anything is computed or written: one file never mixes two runs. A policy is
loaded per scenario, so a file it names that changes while the run goes on is refused there too
(`check_unchanged`), with the rows done before it kept.
Backends: in-process (`workers=1`), `processes` (a process pool) or `ray` (Ray tasks, on a local Ray
or on the cluster at `ray_address`); all give the same rows up to the timing columns.
"""
from __future__ import annotations

import glob
import hashlib
import io
import json
import math
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from .errors import InstanceError, SolverError
from .scenarios import ScenarioSource, Setting

KEY_COLUMNS = ("instance", "scenario", "method")
FINGERPRINT_COLUMN = "fingerprint"
META_VERSION = 2
TIMING_COLUMNS = ("exec_time_s", "setup_time_s", "decide_time_s", "wall_time_s")
_META_KEY = b"etruck_evaluate"
_FLUSH_ROWS = 25
_FLUSH_SECONDS = 10.0


# ---------------------------------------------------------------------------- resolving inputs

def resolve_sources(source: Any, network: str = "synthetic", mode: str | None = None) -> list[ScenarioSource]:
    """Settings ('10T3S'), instance files, globs, `Instance` objects, or a list of them."""
    items = list(source) if isinstance(source, (list, tuple)) else [source]
    if not items:
        raise InstanceError("evaluate", "source", "give at least one setting or instance file")
    out: list[ScenarioSource] = []
    net_cache: dict[str, tuple[Any, str]] = {}
    for item in items:
        for src in _resolve_one(item, network, mode, net_cache):
            if any(s.name == src.name for s in out):
                raise InstanceError(src.name, "source", "listed twice")
            out.append(src)
    return out


def _resolve_one(item: Any, network: str, mode: str | None, net_cache: dict) -> list[ScenarioSource]:
    from .instance import Instance

    if isinstance(item, Instance):
        return [ScenarioSource.fixed(item)]
    text = os.fspath(item)
    if Path(text).is_file():
        return [ScenarioSource.from_file(text)]
    if any(ch in text for ch in "*?["):
        files = sorted(glob.glob(text))
        if not files:
            raise InstanceError(text, "--instances", "the pattern matches no file")
        return [ScenarioSource.from_file(f) for f in files]
    if text.lower().endswith(".json") or os.sep in text:
        raise InstanceError(text, "(file)", "no such file")
    setting = Setting.parse(text, mode)  # the mode as `etruck generate` when none is given
    if network not in net_cache:
        from .network import resolve_network

        net_cache[network] = resolve_network(network)
    return [ScenarioSource(network, [setting], resolved=net_cache[network])]


def split_methods(text: str) -> list[str]:
    """'milp:time_limit=30,mip_gap=0.01,heuristic' → ['milp:time_limit=30,mip_gap=0.01', 'heuristic']:
    a comma-separated piece with '=' and no ':' is one more option of the method before it."""
    out: list[str] = []
    for piece in (x.strip() for x in text.split(",")):
        if not piece:
            continue
        if out and "=" in piece and ":" not in piece and ":" in out[-1]:
            out[-1] += "," + piece
        else:
            out.append(piece)
    return out


def resolve_methods(methods: str | Sequence[str]) -> list[tuple[str, str]]:
    """(label, spec to load) per method; 'file.py:Class' is made absolute for the workers."""
    from .policies.registry import policy_names

    if isinstance(methods, str):
        methods = split_methods(methods)
    if not methods:
        raise InstanceError("--methods", "methods", "give at least one method")
    known = policy_names()
    out = []
    for m in methods:
        name, _, arg = m.partition(":")
        if name in known:
            out.append((m, m))
        elif name.endswith(".py"):
            if not Path(name).is_file():
                raise InstanceError(name, "--methods", "policy file does not exist")
            out.append((m, f"{Path(name).resolve()}:{arg}"))
        else:
            raise InstanceError("--methods", "methods",
                                f"unknown method {m!r} (known: {', '.join(known)}, or path.py:Class)")
        if [lbl for lbl, _ in out].count(m) > 1:
            raise InstanceError("--methods", "methods", f"{m!r} listed twice")
    return out


# ---------------------------------------------------------------------------- fingerprints

def _sha(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def package_version() -> str:
    """The installed etruck-opt version ('unknown' when run from a tree that is not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("etruck-opt")
    except PackageNotFoundError:
        return "unknown"


@dataclass(frozen=True)
class Part:
    """One part of a row's provenance: a content hash and what it stands for, in words."""

    fingerprint: str
    what: str


@dataclass(frozen=True)
class Provenance:
    """What produced the rows of an evaluation: the run (seed, noise, package version) and, per
    source and per method label, a content fingerprint. `row_fingerprint` combines them with a
    row's scenario seed into the value of its `fingerprint` column."""

    seed: int
    deterministic: bool
    package: str
    sources: dict[str, Part] = field(default_factory=dict)
    methods: dict[str, Part] = field(default_factory=dict)

    def row_fingerprint(self, source: str, method: str, scenario: int) -> str:
        """The fingerprint of the row (source, scenario, method) made by this run."""
        return _sha([self.sources[source].fingerprint, self.methods[method].fingerprint, int(scenario),
                     self.seed, self.deterministic, self.package])[len("sha256:"):][:32]

    def to_meta(self) -> dict:
        """The JSON object stored in the results file's metadata."""
        return {"version": META_VERSION, "seed": self.seed, "deterministic": self.deterministic,
                "package": self.package,
                "sources": {k: [p.fingerprint, p.what] for k, p in self.sources.items()},
                "methods": {k: [p.fingerprint, p.what] for k, p in self.methods.items()}}

    @staticmethod
    def from_meta(meta: dict, path: Any) -> "Provenance":
        """The provenance stored in a results file; InstanceError when there is none (a file etruck
        did not write, or one from an etruck without fingerprints)."""
        if not meta or meta.get("version") != META_VERSION:
            raise InstanceError(path, "fingerprint", "the file has no etruck evaluate fingerprints (written by "
                                "another program or an older etruck), so its rows cannot be resumed: use another "
                                "-o, or delete the file")
        try:
            parts = {key: {k: Part(str(v[0]), str(v[1])) for k, v in meta[key].items()}
                     for key in ("sources", "methods")}
            return Provenance(int(meta["seed"]), bool(meta["deterministic"]), str(meta["package"]), **parts)
        except (KeyError, TypeError, ValueError, IndexError, AttributeError):
            raise InstanceError(path, "fingerprint", "the file's fingerprint metadata is damaged: use another -o, "
                                "or delete the file") from None


def _file_parts(spec: str) -> list[str]:
    """The existing files a method spec names ('x.py:Class', 'name:PATH', 'PATH.json'); for a learned
    method without a checkpoint path, every shipped checkpoint it may load (so that rows of an
    earlier checkpoint are never taken for the current one's)."""
    from .learn.policies import learned_methods, parse_arg, shipped_checkpoints

    name, _, arg = spec.partition(":")
    files = [p for p in dict.fromkeys((spec, name, arg)) if p and Path(p).is_file()]
    if name in learned_methods() and parse_arg(arg)[0] is None:
        files += [str(p) for p, _ in shipped_checkpoints(name)]
    return files


def file_hashes(spec: str) -> dict[str, str]:
    """The content hash of every file a method spec names (`_file_parts`), by path."""
    return {path: "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest() for path in _file_parts(spec)}


def file_stamps(paths: Sequence[str]) -> dict[str, tuple[int, int]]:
    """(size, modification time in ns) of each file: what `check_unchanged` compares first."""
    out = {}
    for path in paths:
        st = os.stat(path)
        out[path] = (st.st_size, st.st_mtime_ns)
    return out


def check_unchanged(spec: str, hashes: dict[str, str], stamps: dict[str, tuple[int, int]]) -> None:
    """Refuse a method whose files changed since the evaluation started: its policy is loaded per
    scenario, so its rows would not record what produced them. A file whose size and modification
    time are those it had at the start is taken as unchanged; another is hashed again."""
    paths = _file_parts(spec)
    now = file_stamps(paths)
    if now == stamps and set(paths) == set(hashes):
        return
    again = file_hashes(spec)
    for path in sorted(set(again) | set(hashes)):
        if again.get(path) != hashes.get(path):
            raise InstanceError(path, "content", "changed while the evaluation ran (its rows would not record what "
                                "produced them): run it again")


def method_part(label: str, spec: str, hashes: dict[str, str] | None = None) -> Part:
    """A method's fingerprint: its label (the spec with its options, as given) and the content of
    every file the spec names (a policy file, a plan, a checkpoint; `hashes` when already read)."""
    files = {Path(path).name: h for path, h in (file_hashes(spec) if hashes is None else hashes).items()}
    what = f"method {label!r}" + "".join(f", {n} {h[:19]}…" for n, h in files.items())
    return Part(_sha({"label": label, "files": sorted(files.items())}), what)


def source_part(src: ScenarioSource) -> Part:
    """A source's fingerprint: the instance's content hash, or the settings (with their modes) and
    the network's content for instances drawn per scenario."""
    from .plan import instance_fingerprint, network_fingerprint

    if src.instance is not None:
        fp = instance_fingerprint(src.instance)
        return Part(fp, f"instance content {fp[:19]}…")
    net = network_fingerprint(src.net)
    settings = [(s.name, s.mode) for s in src.settings]
    return Part(_sha({"settings": settings, "network": net}), f"{src.fingerprint} (network content {net[:19]}…)")


def _noise(deterministic: bool) -> str:
    return "the noise off (--deterministic)" if deterministic else "the noise on"


def check_resume(path: Any, old: Provenance, rows: Any, new: Provenance) -> None:
    """Refuse (InstanceError naming what changed) to resume into `path` when its rows were not all
    made as this run would make them: rows that do not match the file's own fingerprints, or a
    different seed, noise, package version, source content or method."""
    if FINGERPRINT_COLUMN not in rows.columns:
        raise InstanceError(path, "fingerprint", "the rows carry no fingerprint column: use another -o, "
                            "or delete the file")
    for k, (src, scen, meth, fp) in enumerate(zip(rows["instance"], rows["scenario"], rows["method"],
                                                    rows[FINGERPRINT_COLUMN])):
        if src not in old.sources or meth not in old.methods or old.row_fingerprint(src, meth, scen) != fp:
            raise InstanceError(path, "fingerprint", f"row {k} ({src}, scenario {scen}, {meth}) does not match the "
                                "file's fingerprints (changed outside etruck?): use another -o, or delete the file")
    tail = " (use another -o, or delete the file)"
    if old.seed != new.seed:
        raise InstanceError(path, "fingerprint", f"rows were made with --seed {old.seed}, this run uses "
                            f"--seed {new.seed}{tail}")
    if old.deterministic != new.deterministic:
        raise InstanceError(path, "fingerprint", f"rows were made with {_noise(old.deterministic)}, this run has "
                            f"{_noise(new.deterministic)}{tail}")
    if old.package != new.package:
        raise InstanceError(path, "fingerprint", f"rows were made by etruck-opt {old.package}, this is "
                            f"{new.package}{tail}")
    for kind, o, n in (("source", old.sources, new.sources), ("method", old.methods, new.methods)):
        for key, part in n.items():
            have = o.get(key)
            if have is not None and have.fingerprint != part.fingerprint:
                raise InstanceError(path, "fingerprint", f"rows of {kind} {key!r} were made from {have.what}, "
                                    f"this run's is {part.what}{tail}")


# ---------------------------------------------------------------------------- one episode

class _Timed:
    """Wraps a policy to time `reset` (planners may solve there); everything else passes through."""

    def __init__(self, policy: Any):
        self._policy = policy
        self.reset_s = 0.0

    def reset(self, sim: Any, seed: int) -> None:
        t0 = time.perf_counter()
        self._policy.reset(sim, seed)
        self.reset_s += time.perf_counter() - t0

    def act(self, decision: Any) -> Any:
        return self._policy.act(decision)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._policy, name)


def run_unit(source: ScenarioSource, scenario_seed: int, label: str, spec: str, base_seed: int,
             deterministic: bool = False, instance: Any = None) -> dict:
    """One (scenario, method) row: a fresh policy and simulator, the episode, its metrics and stats."""
    from .policies import load_policy
    from .policies.planned import instance_to_run
    from .sim.engine import Simulator
    from .sim.runner import run_episode

    inst = instance if instance is not None else source.make(scenario_seed)
    t0 = time.perf_counter()
    policy = load_policy(spec, inst, base_seed)
    built = time.perf_counter() - t0
    timed = _Timed(policy)
    sim = Simulator(instance_to_run(inst, policy, spec), deterministic=True if deterministic else None)
    metrics = run_episode(sim, timed, scenario_seed)
    wall = time.perf_counter() - t0
    setting = source.settings[0]
    row: dict[str, Any] = {"instance": source.name, "scenario": int(scenario_seed), "method": label,
                           "trucks": setting.trucks, "stops": setting.stops, **metrics.row()}
    row["truncated"] = bool(row["truncated"])
    row["decide_time_s"] = row["exec_time_s"]
    row["setup_time_s"] = built + timed.reset_s
    row["exec_time_s"] = row["decide_time_s"] + row["setup_time_s"]
    row["wall_time_s"] = wall
    left_out = getattr(getattr(policy, "plan", None), "unplanned", ())
    if left_out:  # a partial plan: the trucks it left out did not succeed
        row["success"] = 0.0
        row["failures"] = row["failures"] + len(left_out)
    row["plan_unplanned"] = float(len(left_out))
    stats = getattr(policy, "last_stats", None)
    if isinstance(stats, dict):
        for k, v in stats.items():
            col = str(k) if str(k) not in row else f"stat_{k}"
            val = _scalar(v)
            if val is not None:
                row[col] = val
    return row


def _scalar(v: Any) -> Any:
    if v is None:
        return None
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)):
        return float(v)
    if hasattr(v, "item") and callable(v.item):  # numpy scalars
        try:
            return _scalar(v.item())
        except (TypeError, ValueError):
            pass
    if isinstance(v, str):
        return v
    return json.dumps(v, default=str)


# ---------------------------------------------------------------------------- workers

_CTX: dict[str, Any] = {}


def _run_chunk(ctx: dict, chunk: list[tuple]) -> dict:
    """Run units (source key, scenario seed, label, spec); the instance is drawn once per scenario.
    Never raises: errors come back as data so that every backend reports them alike."""
    from .policies.registry import policy_names

    rows = []
    last: tuple | None = None
    inst = None
    unit = None
    try:
        policy_names()  # import the registry and its plug-ins before any timing starts
        for unit in chunk:
            key, seed, label, spec = unit
            src = ctx["sources"][key]
            if last != (key, seed):
                inst, last = src.make(seed), (key, seed)
            check_unchanged(spec, *ctx["files"][label])
            rows.append(run_unit(src, seed, label, spec, ctx["seed"], ctx["deterministic"], inst))
    except InstanceError as exc:
        return {"rows": rows, "error": ("instance", (exc.file, exc.field, exc.reason), unit, "")}
    except SolverError as exc:
        return {"rows": rows, "error": ("solver", (exc.reason, exc.field, exc.file), unit, "")}
    except Exception as exc:  # a policy's bug: report which unit, keep the finished rows
        return {"rows": rows, "error": ("other", (f"{type(exc).__name__}: {exc}",), unit, traceback.format_exc())}
    return {"rows": rows}


def _init_worker(ctx_bytes: bytes) -> None:
    import pickle

    _CTX["ctx"] = pickle.loads(ctx_bytes)


def _pool_chunk(chunk: list[tuple]) -> dict:
    return _run_chunk(_CTX["ctx"], chunk)


def _ray_chunk(ctx_box: list, ctx_id: str, chunk: list[tuple]) -> dict:
    """Ray task body: the shared context travels once through the object store, cached per worker."""
    if _CTX.get("ray_id") != ctx_id:
        import ray

        _CTX["ray_ctx"], _CTX["ray_id"] = ray.get(ctx_box[0]), ctx_id
    return _run_chunk(_CTX["ray_ctx"], chunk)


def _raise_remote(err: tuple) -> None:
    kind, args, unit, tb = err
    if kind == "instance":
        raise InstanceError(*args)
    if kind == "solver":
        raise SolverError(*args)
    where = f"method {unit[2]!r} on {unit[0]} scenario {unit[1]}" if unit else "evaluation"
    raise RuntimeError(f"{where} failed: {args[0]}\n{tb}")


def _backend_inline(ctx: dict, chunks: list, workers: int, ray_address: str | None,
                    on_result: Callable[[dict], bool]) -> None:
    for chunk in chunks:
        if not on_result(_run_chunk(ctx, chunk)):
            return


def _backend_processes(ctx: dict, chunks: list, workers: int, ray_address: str | None,
                       on_result: Callable[[dict], bool]) -> None:
    import pickle
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    with ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context(),
                             initializer=_init_worker, initargs=(pickle.dumps(ctx),)) as pool:
        pending = {pool.submit(_pool_chunk, c) for c in chunks}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    if not on_result(fut.result()):
                        return
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _mp_context() -> Any:
    """spawn (no inherited threads or locks from torch or ray, the same on every platform), unless the
    main module cannot be imported again by a child (`python - <<EOF`): then fork, where available."""
    import multiprocessing

    main_file = getattr(sys.modules.get("__main__"), "__file__", None)
    if main_file is not None and not os.path.isfile(main_file) and "fork" in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


def _backend_ray(ctx: dict, chunks: list, workers: int, ray_address: str | None,
                 on_result: Callable[[dict], bool]) -> None:
    try:
        import ray
    except ImportError:
        raise SolverError("needs Ray: pip install -e \".[ray]\" (or pip install \"ray[default]\")",
                          "backend", "--backend ray") from None
    import logging
    import uuid

    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR)
        if ray_address:
            kwargs["address"] = ray_address
        else:  # a fresh local Ray, even when another one runs on this machine
            kwargs.update(address="local", num_cpus=workers)
        ray.init(**kwargs)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=2)(_ray_chunk)
        box = [ray.put(ctx)]
        ctx_id = uuid.uuid4().hex
        pending = [task.remote(box, ctx_id, c) for c in chunks]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                if not on_result(ray.get(ref)):
                    for p in pending:
                        ray.cancel(p, force=False)
                    return
    finally:
        if started:
            ray.shutdown()


BACKENDS = {"inline": _backend_inline, "processes": _backend_processes, "ray": _backend_ray}


# ---------------------------------------------------------------------------- the table on disk

def read_results(path: str | os.PathLike) -> tuple[Any, dict]:
    """The rows of an evaluation file and its metadata (`Provenance.to_meta()` for files etruck wrote)."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except FileNotFoundError:
        raise InstanceError(path, "(file)", "no such file") from None
    except Exception as exc:  # noqa: BLE001  (pyarrow raises several types for a bad file)
        raise InstanceError(path, "(file)", f"not a readable parquet file ({type(exc).__name__})") from None
    raw = (table.schema.metadata or {}).get(_META_KEY)
    meta = json.loads(raw) if raw else {}
    df = table.to_pandas()
    missing = [c for c in KEY_COLUMNS if c not in df.columns]
    if missing:
        raise InstanceError(path, missing[0], "column missing: not an `etruck evaluate` results file")
    return df, meta


def write_results(path: str | os.PathLike, df: Any, meta: dict) -> None:
    """Atomically (temporary file + rename) write the rows with their metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .util import atomic_write_bytes

    table = pa.Table.from_pandas(_clean(df), preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), _META_KEY: json.dumps(meta).encode()})
    buf = io.BytesIO()
    pq.write_table(table, buf)
    atomic_write_bytes(path, buf.getvalue())


def _clean(df: Any) -> Any:
    """Object columns mixing strings and NaN (a stat only some methods report) → None for missing."""
    df = df.copy()
    for col in df.columns:
        if df[col].dtype == object:
            df[col] = [None if isinstance(v, float) and math.isnan(v) else v for v in df[col]]
    return df


def _order(df: Any, sources: list[str], methods: list[str]) -> Any:
    """Deterministic row order: sources and methods as given (others after, by name), scenario."""
    s_rank = {k: i for i, k in enumerate(sources)}
    m_rank = {k: i for i, k in enumerate(methods)}
    big = len(sources) + len(methods) + 1
    keys = df.assign(_s=df["instance"].map(lambda k: s_rank.get(k, big)),
                     _m=df["method"].map(lambda k: m_rank.get(k, big)))
    keys = keys.sort_values(["_s", "instance", "scenario", "_m", "method"], kind="mergesort")
    return keys.drop(columns=["_s", "_m"]).reset_index(drop=True)


# ---------------------------------------------------------------------------- evaluate

def evaluate(source: Any, methods: str | Sequence[str], scenarios: int = 200, seed: int = 0, workers: int = 1,
             backend: str = "processes", ray_address: str | None = None, output: str | os.PathLike | None = None,
             network: str = "synthetic", mode: str | None = None, deterministic: bool = False,
             progress: bool | None = None, max_rows: int | None = None, chunk_size: int | None = None) -> Any:
    """Run every method on scenarios seed … seed + scenarios − 1 of every source; returns the rows
    of this run (resumed ones included) as a DataFrame, in a deterministic order.

    `workers=1` with the processes backend runs in this process. `max_rows` is a testing hook: stop
    (as if killed) once at least that many new rows are done; `chunk_size` sets units per task."""
    import pandas as pd

    if scenarios < 1:
        raise InstanceError("--scenarios", "scenarios", "must be ≥ 1")
    if workers < 1:
        raise InstanceError("--workers", "workers", "must be ≥ 1")
    if backend not in ("processes", "ray"):
        raise InstanceError("--backend", "backend", f"{backend!r} is not one of processes, ray")
    srcs = resolve_sources(source, network, mode)
    meths = resolve_methods(methods)
    labels = [lbl for lbl, _ in meths]
    stamps = {lbl: file_stamps(_file_parts(spec)) for lbl, spec in meths}  # checked before every unit
    hashes = {lbl: file_hashes(spec) for lbl, spec in meths}
    prov = Provenance(int(seed), bool(deterministic), package_version(), {s.name: source_part(s) for s in srcs},
                      {lbl: method_part(lbl, spec, hashes[lbl]) for lbl, spec in meths})
    old = None
    if output is not None and Path(output).exists():
        old, old_meta = read_results(output)
        old_prov = Provenance.from_meta(old_meta, output)
        check_resume(output, old_prov, old, prov)
        prov = Provenance(prov.seed, prov.deterministic, prov.package, {**old_prov.sources, **prov.sources},
                          {**old_prov.methods, **prov.methods})
        changed = prov != old_prov
    meta = prov.to_meta()
    done = set()
    if old is not None:
        done = set(zip(old["instance"], old["scenario"].astype(int), old["method"]))
    units = [(s.name, seed + k, lbl, spec) for s in srcs for k in range(scenarios) for lbl, spec in meths
             if (s.name, seed + k, lbl) not in done]
    new_rows: list[dict] = []
    state = {"flushed": 0, "t": time.monotonic()}

    def table() -> Any:
        parts = [p for p in (old, pd.DataFrame(new_rows) if new_rows else None) if p is not None]
        if not parts:
            return pd.DataFrame(columns=list(KEY_COLUMNS))
        df = pd.concat(parts, ignore_index=True) if len(parts) > 1 else parts[0]
        return _order(df, [s.name for s in srcs], labels)

    def flush(force: bool = False) -> None:
        if output is None or len(new_rows) == state["flushed"]:
            return
        if force or len(new_rows) - state["flushed"] >= _FLUSH_ROWS or time.monotonic() - state["t"] > _FLUSH_SECONDS:
            write_results(output, table(), meta)
            state["flushed"], state["t"] = len(new_rows), time.monotonic()

    if units:
        ctx = {"sources": {s.name: s for s in srcs}, "seed": seed, "deterministic": bool(deterministic),
               "files": {lbl: (hashes[lbl], stamps[lbl]) for lbl in hashes}}
        parallel = workers > 1 or backend == "ray"
        size = chunk_size or (max(1, min(16, len(units) // (workers * 8))) if parallel else 1)
        chunks = [units[i:i + size] for i in range(0, len(units), size)]
        run = BACKENDS[backend if parallel else "inline"]
        show = sys.stderr.isatty() if progress is None else progress
        error: list[tuple] = []
        with _Progress(len(units), f"evaluate ({backend}, {workers} worker{'s' * (workers > 1)})", show) as bar:
            def on_result(res: dict) -> bool:
                for row in res["rows"]:
                    row[FINGERPRINT_COLUMN] = prov.row_fingerprint(row["instance"], row["method"], row["scenario"])
                new_rows.extend(res["rows"])
                bar.advance(len(res["rows"]))
                if "error" in res:
                    error.append(res["error"])
                    return False
                flush()
                return max_rows is None or len(new_rows) < max_rows

            try:
                run(ctx, chunks, workers, ray_address, on_result)
            finally:
                flush(force=True)
        if error:
            _raise_remote(error[0])
    elif output is not None and old is not None and changed:
        write_results(output, table(), meta)  # nothing to run, but record the sources and methods of this run
    df = table()
    wanted = df["instance"].isin([s.name for s in srcs]) & df["method"].isin(labels) & \
        df["scenario"].between(seed, seed + scenarios - 1)
    return df[wanted].reset_index(drop=True)


class _Progress:
    """A rich progress bar with an ETA on stderr (or nothing)."""

    def __init__(self, total: int, label: str, show: bool):
        self.total, self.label, self.show = total, label, show
        self._prog = None

    def __enter__(self) -> "_Progress":
        if self.show:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn, TimeRemainingColumn

            self._prog = Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                                  TimeElapsedColumn(), "eta", TimeRemainingColumn(), console=Console(stderr=True),
                                  transient=False)
            self._prog.__enter__()
            self._task = self._prog.add_task(self.label, total=self.total)
        return self

    def advance(self, n: int) -> None:
        if self._prog is not None:
            self._prog.advance(self._task, n)

    def __exit__(self, *exc: Any) -> None:
        if self._prog is not None:
            self._prog.__exit__(*exc)


def summary(df: Any) -> Any:
    """Per (instance, method): rows, mean reward, success %, mean exec time and summed wall time."""
    g = df.groupby(["instance", "method"], sort=False)
    out = g.agg(rows=("reward", "size"), reward=("reward", "mean"), success=("success", "mean"),
                exec_time_s=("exec_time_s", "mean"), wall_time_s=("wall_time_s", "sum"))
    out["success"] *= 100.0
    return out.reset_index()


def iter_setting_grid(trucks: Iterable[int], stops: Iterable[int]) -> list[str]:
    """Setting names of a trucks × stops grid, e.g. ['1T1S', '1T2S', …]."""
    return [f"{t}T{s}S" for t in trucks for s in stops]
