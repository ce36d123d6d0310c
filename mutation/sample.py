"""Keep a seeded random sample of a cosmic-ray session's pending mutants; skip the rest.

    python mutation/sample.py SESSION.sqlite --size 120 --seed 16 [--modules transcription mpc]

The sample is stratified by module (each module keeps its share of the mutants, at least
one), so a sampled run estimates the kill rate of the whole selection.
"""

from __future__ import annotations

import argparse
import random
from collections import defaultdict

from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import WorkerOutcome, WorkResult


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("session", help="the cosmic-ray session database")
    parser.add_argument("--size", type=int, required=True, help="mutants to keep")
    parser.add_argument("--seed", type=int, default=16)
    parser.add_argument("--modules", nargs="*", default=None, help="module path prefixes")
    args = parser.parse_args(argv)
    if args.size < 1:
        raise SystemExit("--size must be positive")
    with use_db(args.session, WorkDB.Mode.open) as db:
        pending = list(db.pending_work_items)
        by_module = defaultdict(list)
        for item in pending:
            path = str(item.mutations[0].module_path)
            if args.modules is None or any(path.startswith(m) for m in args.modules):
                by_module[path].append(item)
        total = sum(len(v) for v in by_module.values())
        rng = random.Random(args.seed)
        keep = set()
        for path in sorted(by_module):
            items = by_module[path]
            share = max(1, round(args.size * len(items) / total))
            keep.update(i.job_id for i in rng.sample(items, min(share, len(items))))
        skip = [i.job_id for i in pending if i.job_id not in keep]
        db.set_multiple_results(
            skip, WorkResult(output="not in the sample", worker_outcome=WorkerOutcome.SKIPPED)
        )
    print(
        f"kept {len(keep)} of {total} mutants in {len(by_module)} modules; {len(pending)} pending"
    )


if __name__ == "__main__":
    main()
