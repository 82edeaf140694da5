"""The price of the built-in exploration on the three-unicycle example (issue 5).

Times plain ``pipeline.solve`` (the small built-in exploration) against a single solve
(``explore=0``), for the direct and the indirect method, cold (solver cache cleared before
every repeat, so building is included) and warm; medians over repeats and the ratio, in the
same run. Writes ``benchmarks/_out/default_price.json``.

Usage::

    python benchmarks/default_price.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from lieswarm import pipeline
from lieswarm.testing import three_unicycles
from timing import repeat_timed


def timed(problem, repeats, cold, **options):
    return repeat_timed(lambda: pipeline.solve(problem, intervals=200, **options), repeats, cold)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    arguments = parser.parse_args()
    problem = three_unicycles()
    record = {}
    for method in ("direct", "indirect"):
        for cold in (True, False):
            label = f"{method}, {'cold' if cold else 'warm'}"
            default, default_times = timed(problem, arguments.repeats, cold, method=method)
            single, single_times = timed(problem, arguments.repeats, cold, method=method, explore=0)
            record[label] = {
                "default_median_s": statistics.median(default_times),
                "single_median_s": statistics.median(single_times),
                "ratio": statistics.median(default_times) / statistics.median(single_times),
                "default_cost": default.cost,
                "single_cost": single.cost,
                "default_certified": default.certified if method == "indirect" else None,
                "guesses": default.exploration.tried if default.exploration else 0,
            }
            item = record[label]
            print(
                f"{label:>15}: default {item['default_median_s']:.3f} s (J={default.cost:.10g}), "
                f"single {item['single_median_s']:.3f} s (J={single.cost:.10g}), ratio {item['ratio']:.2f}",
                flush=True,
            )
    out = Path(__file__).resolve().parent / "_out"
    out.mkdir(exist_ok=True)
    (out / "default_price.json").write_text(json.dumps(record, indent=2, default=float))


if __name__ == "__main__":
    main()
