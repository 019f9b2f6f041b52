"""A seeded mutation fuzzer over a valid instance file: no mutant gives a traceback, a hang, or a
refusal that is not one line (issue 13 §2); `benchmarks/fuzz_instances.py` runs thousands."""
from etruck_opt.fuzz import base_document, mutate, run_mutants


def test_mutants_are_accepted_or_refused_in_one_line(tmp_path):
    report = run_mutants(220, seed=7, folder=tmp_path)
    assert report.tried == 220
    assert report.defects == []
    assert report.refused > 50 and report.accepted > 20  # the mutations reach both outcomes


def test_mutants_are_reproducible_and_vary():
    import random

    def draw(seed):
        rng = random.Random(seed)
        return [mutate(base_document(), rng) for _ in range(30)]

    a = draw(3)
    assert a == draw(3)  # same seed, same mutants, in any process
    assert a != draw(4) and len(set(a)) > 20  # other seeds and successive draws differ
