"""``halfquad animate``: the Aero seen from above, several policies side by side, as a GIF.

Each policy runs ``lab_square`` (or another reference) on the same plant in its own
``HalfQuadYawEnv(render_mode="rgb_array")``; the frames of the window ``--start`` to
``--end`` (the scored +90 deg step at 10 s by default) are placed side by side, each
labelled with its policy, and written as one looping GIF (Pillow, atomically).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from agents.commands.args import add_deprecated_alias, add_profile_arg, add_schedule_arg, check_outputs, seed_arg
from agents.policies.loading import POLICY_HELP

__all__ = ["add_parser", "run", "frames_of"]


def frames_of(
    policy: Any, dt: float, profile: str, schedule: str, start: float, end: float, fps: float, seed: int = 0
) -> list[np.ndarray]:
    """The rendered frames of one episode of ``policy`` between ``start`` and ``end`` s, ``fps`` a second."""
    from halfquad_gym.benchmark import run_episode
    from halfquad_gym.env import HalfQuadYawEnv

    every = max(1, round(1.0 / (fps * dt)))
    env = HalfQuadYawEnv(profile=profile, dt=dt, schedule=schedule, episode_seconds=end + dt, render_mode="rgb_array")
    frames: list[np.ndarray] = []

    def grab(k: int, obs: Any, info: Any) -> None:
        if k % every == 0 and start - 1e-9 <= k * dt <= end + 1e-9:
            frame = env.render()
            assert frame is not None  # rgb_array mode
            frames.append(frame)

    try:
        run_episode(policy, env, seed=seed, on_step=grab)
    finally:
        env.close()
    return frames


def add_parser(sub: Any) -> None:
    """Add the ``animate`` subcommand to the ``halfquad`` parser."""
    p = sub.add_parser("animate", help="policies side by side on the Aero seen from above, as a GIF")
    p.add_argument("--policies", nargs="+", default=["pretrained", "pd"], help=f"each one of: {POLICY_HELP}")
    add_profile_arg(p)
    add_schedule_arg(p)
    p.add_argument("--start", type=float, default=9.0, help="first frame, s (default 9: before the scored step)")
    p.add_argument("--end", type=float, default=14.0, help="last frame, s (default 14)")
    p.add_argument("--fps", type=float, default=10.0, help="frames a second of episode time and of the GIF")
    p.add_argument("--seed", type=seed_arg, default=0, help="seed of the episode: the plant and its noise (default 0)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--gif", metavar="FILE.gif", help="the GIF to write")
    add_deprecated_alias(g, "--out", "--gif", "gif")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``halfquad animate``."""
    from PIL import Image, ImageDraw

    from agents.policies.loading import load_policy
    from halfquad_gym.fileio import atomic_path

    if not (0.0 <= args.start < args.end <= 120.0):
        raise ValueError(f"--start {args.start} / --end {args.end}: need 0 <= start < end <= 120 s")
    if not 0.5 <= args.fps <= 50.0:
        raise ValueError(f"--fps {args.fps}: allowed 0.5 to 50 frames a second")
    check_outputs({"--gif": args.gif})
    columns = []
    for spec in args.policies:
        policy, dt = load_policy(spec)
        frames = frames_of(policy, dt, args.profile, args.schedule, args.start, args.end, args.fps, args.seed)
        print(f"{spec}: {len(frames)} frames", flush=True)
        columns.append((spec, frames))
    n = min(len(f) for _, f in columns)
    images = []
    for i in range(n):
        row = Image.fromarray(np.concatenate([f[i] for _, f in columns], axis=1))
        draw = ImageDraw.Draw(row)
        for j, (spec, f) in enumerate(columns):
            draw.text((j * f[i].shape[1] + 10, f[i].shape[0] - 20), spec.split("/")[-1], fill=(20, 20, 20))
        images.append(row.convert("P", palette=Image.Palette.ADAPTIVE, colors=64))
    with atomic_path(args.gif, suffix=".gif") as tmp:
        images[0].save(
            tmp, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / args.fps), loop=0
        )
    print(f"wrote {args.gif} ({n} frames, {len(columns)} policies)")
    return 0
