"""The scripted-noise study (issue 17): the least confident 20 % of the rows hold at least half of the wrong rows.

22 synthetic suite episodes (seeds 0 and 1, 15 Hz) are labelled with K = 3 samples per phase through the real
test server answering as a weak model (``support/noisy_model.py``: on 20 % of the phases one arm has a wrong
reading that each sample gives with probability 0.5, so the majority is wrong on about half of them). Arm
rows are scored against the ground truth and ranked by confidence, by count (``support/confidence_study.py``;
wrong: kind or object off the truth over more than half the row; ties at the cut shared evenly).
``bench/confidence.py`` prints the same study over more seeds and K values.
"""

from __future__ import annotations

from phaselabel.datasets.synthetic import benchmark_suite, generate
from support.confidence_study import label_with_noise, mean, scored_rows, wrong_share_in_doubt


def test_the_least_confident_fifth_of_the_rows_holds_at_least_half_of_the_wrong_rows() -> None:
    rows = []
    phases = requests = unsure = 0
    for i, (scenario, seed, fps) in enumerate(benchmark_suite(seeds=(0, 1), fps_values=(15.0,))):
        item = generate(scenario, seed=seed, fps=fps)
        labels, model, n = label_with_noise(item, samples=3, model={"seed": i, "unsure_fraction": 0.2})
        rows += scored_rows(f"{scenario}:{seed}", item, labels)
        phases += len(labels.reasoning.phases)
        requests += n
        unsure += sum(r is not None for r in model.readings.values())
        assert all(p.vote is not None and len(p.samples) == 3 for p in labels.reasoning.phases)
    wrong = [r for r in rows if r.wrong]
    assert requests == 3 * phases  # K calls per phase, no retries
    assert unsure >= 0.1 * phases and len(wrong) >= 15  # the study has something to find
    assert wrong_share_in_doubt(rows, 0.2) >= 0.5
    assert mean([r.confidence for r in wrong]) < mean([r.confidence for r in rows if not r.wrong]) - 0.15
