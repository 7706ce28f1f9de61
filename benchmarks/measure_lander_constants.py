"""Re-measure the Lunar Lander standardization constants.

Rolls out uniform-random parameter vectors with the reset seed of the domain
and prints the mean and the (ddof=0) standard deviation of the raw features,
ready to paste into ``FEATURE_MEAN`` / ``FEATURE_STD`` of
``src/dempref/domains/lunar_lander.py``, and the rollout speed.

    python benchmarks/measure_lander_constants.py [--n 2000] [--rng 0] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dempref.domains.lunar_lander import (
    FEATURE_MEAN,
    FEATURE_NAMES,
    FEATURE_STD,
    LunarLander,
    raw_features,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000, help="random trajectories")
    parser.add_argument("--rng", type=int, default=0, help="seed of the parameter draw")
    parser.add_argument("--seed", type=int, default=0, help="reset seed of the lander")
    args = parser.parse_args()

    domain = LunarLander(seed=args.seed)
    params = domain.sample_params(args.n, rng=args.rng)
    start = time.perf_counter()
    trajectories = [domain.rollout(row) for row in params]
    elapsed = time.perf_counter() - start
    raw = np.stack([raw_features(t.states) for t in trajectories])
    lengths = np.array([len(t.controls) for t in trajectories])
    domain.close()

    mean, std = raw.mean(axis=0), raw.std(axis=0)
    print(f"{args.n} trajectories in {elapsed:.1f} s ({args.n / elapsed:.0f} per second)")
    print(
        f"episode steps: mean {lengths.mean():.1f}, min {lengths.min()}, "
        f"ended early {np.mean(lengths < domain.horizon):.0%}"
    )
    for name, m, s in zip(FEATURE_NAMES, mean, std, strict=True):
        print(f"  {name:>15}: mean {m: .8f}  std {s:.8f}")
    print(f"FEATURE_MEAN = np.array({np.array2string(mean, separator=', ', precision=8)})")
    print(f"FEATURE_STD = np.array({np.array2string(std, separator=', ', precision=8)})")
    standardized = (raw - FEATURE_MEAN) / FEATURE_STD
    print(
        "with the recorded constants: mean "
        f"{np.round(standardized.mean(axis=0), 3).tolist()}, "
        f"std {np.round(standardized.std(axis=0), 3).tolist()}"
    )


if __name__ == "__main__":
    main()
