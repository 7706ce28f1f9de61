"""``dempref render``: draw a domain's trajectory to a PNG, GIF or MP4 file."""

from __future__ import annotations

import argparse

from dempref.cli._common import (
    add_domain_features_argument,
    check_output_file,
    domain_key,
)
from dempref.ranges import ranged, ranged_list

NAME = "render"
HELP = "render a trajectory of a domain to FILE.png (last frame), FILE.gif or FILE.mp4"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--domain", required=True, metavar="NAME")
    add_domain_features_argument(parser)
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument(
        "--params",
        type=ranged_list("param"),
        metavar="p1,p2,...",
        help="the trajectory's parameters (initial-state values, then controls)",
    )
    what.add_argument(
        "--random",
        type=ranged("seed"),
        metavar="SEED",
        help="a random trajectory drawn with this seed",
    )
    parser.add_argument("--out", required=True, metavar="FILE")
    parser.add_argument(
        "--fps",
        type=ranged("fps"),
        default=None,
        help="frames per second (default: the domain's real time)",
    )


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from dempref.domains import make
    from dempref.util.media import write_frames

    check_output_file("--out", args.out)
    domain = make(domain_key(args.domain, args.domain_features))
    try:
        params = (
            np.asarray(args.params)
            if args.params is not None
            else domain.sample_params(1, rng=args.random)[0]
        )
        trajectory = domain.rollout(params)
        frames = domain.render(trajectory)
        fps = (
            args.fps
            if args.fps is not None
            else _real_time_fps(domain, len(frames), len(trajectory.controls))
        )
        path = write_frames(frames, args.out, fps=fps)
        features = domain.trajectory_features(trajectory)
    finally:
        domain.close()
    shown = ", ".join(f"{n}={v:+.3f}" for n, v in zip(domain.feature_names, features, strict=True))
    print(f"wrote {path} ({len(frames)} frames at {fps:.1f} fps); features: {shown}")
    return 0


def _real_time_fps(domain: object, n_frames: int, n_steps: int) -> float:
    seconds = max(n_steps, 1) * float(getattr(domain, "dt", 0.1))
    return max(1.0, min(60.0, n_frames / seconds))
