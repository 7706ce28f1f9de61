"""Re-measure the standardization constants of the Fetch domain.

Simulates uniform-random trajectories of the training scene, computes their raw
features (goal, table, obstacle) and prints the mean and the population
standard deviation (ddof=0) to paste into ``FEATURE_MEAN`` / ``FEATURE_STD`` of
``src/dempref/domains/fetch.py``. The same constants are used for ``fetch_test``;
its statistics under them are printed for reference.

Usage: python benchmarks/measure_fetch_constants.py [--n 2000] [--seed 0] [--threads 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dempref.domains.fetch import (
    FEATURE_MEAN,
    FEATURE_STD,
    Fetch,
    FetchTest,
    fetch_raw_features,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000, help="random trajectories (default 2000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of sample_params (default 0)")
    parser.add_argument("--threads", type=int, default=2, help="simulation threads (default 2)")
    args = parser.parse_args()

    for cls in (Fetch, FetchTest):
        domain = cls(n_threads=args.threads)
        params = domain.sample_params(args.n, rng=args.seed)
        start = time.perf_counter()
        raw = fetch_raw_features(domain.gripper_paths(params), domain.scene)
        seconds = time.perf_counter() - start
        domain.close()
        mean, std = raw.mean(axis=0), raw.std(axis=0)
        print(f"{domain.name}: {args.n} trajectories in {seconds:.1f} s ({args.n / seconds:.1f}/s)")
        print(f"  raw mean {np.array2string(mean, precision=8, separator=', ')}")
        print(f"  raw std  {np.array2string(std, precision=8, separator=', ')}")
        standardized = (raw - FEATURE_MEAN) / FEATURE_STD
        print(
            f"  with the recorded constants: mean {np.round(standardized.mean(axis=0), 3)}, "
            f"std {np.round(standardized.std(axis=0), 3)}"
        )
    print(f"recorded FEATURE_MEAN = {FEATURE_MEAN.tolist()}")
    print(f"recorded FEATURE_STD = {FEATURE_STD.tolist()}")


if __name__ == "__main__":
    main()
