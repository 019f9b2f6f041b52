"""Fuzz the instance reader and the simulator with seeded mutants of a valid instance (issue 13 §2).

Prints how many mutants were tried, accepted (valid and simulated), refused with one line, and
every defect (traceback, hang, refusal of more than one line). Target: no defect in ≥ 5,000.

    python benchmarks/fuzz_instances.py [--mutants 5000] [--seed 0] [--no-simulate]
"""
from __future__ import annotations

import argparse
import tempfile
import time

from etruck_opt.fuzz import run_mutants


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mutants", type=int, default=5000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-simulate", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        rep = run_mutants(args.mutants, args.seed, folder, simulate=not args.no_simulate)
    print(f"mutants {rep.tried}  accepted {rep.accepted}  refused (one line, exit 2) {rep.refused}  "
          f"defects {len(rep.defects)}  ({time.perf_counter() - t0:.0f} s, seed {args.seed})")
    for i, what in rep.defects[:50]:
        print(f"  mutant {i}: {what}")
    print("no traceback, no hang: MET" if not rep.defects else "no traceback, no hang: NOT MET")
    return 0 if not rep.defects else 1


if __name__ == "__main__":
    raise SystemExit(main())
