"""Run one scripted episode of an environment, print its outcome and optionally write a video.

The script is the naive baseline docs/environments.md measured: accelerate to Table I's impact speed, strike,
keep the palm flat and slide it under the object, then stop. It gets the object onto the palm but
lands it hard, which the environment reports as a ``hard_landing`` failure, not a success::

    MUJOCO_GL=egl python -m dyngrasp_env.show --env dyngrasp/CatchHigh-v0 --video out/catch_high.mp4
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import dyngrasp_env
from dyngrasp_env.tasks import IMPACT_X, get_task
from dyngrasp_env.vocabulary import FAILURES


def slide_under_action(env, t: float, palm_x: float | None = None) -> np.ndarray:
    """Accelerate to the impact speed on the way to the object, slide on under it, stop.

    ``palm_x`` is the palm's x (observation entry 0); ``None`` reads it from ``env``.
    """
    u = env.unwrapped
    task = u.task
    v = task.impact_speed
    t_hit = task.paper_switching_times[0]
    x_stop = IMPACT_X + u.params.object.thickness - u.params.object.length  # object fully over the palm
    a = np.zeros(u.action_space.shape, np.float32)
    x = u.palm_state()[0][0] if palm_x is None else palm_x
    speed = v * min(1.0, t / t_hit) if x > x_stop else 0.0
    a[0] = -speed / u.action_scale[0]
    if a.shape[0] == 4:
        a[3] = -1.0
    return a


def write_video(frames: list[np.ndarray], path: Path, fps: int) -> Path:
    """mp4 through imageio-ffmpeg when installed, else a gif (same frames)."""
    import imageio.v2 as imageio  # the video extra: only when a video is written

    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401 - probe: mp4 needs the video extra's ffmpeg, else a gif

            imageio.mimwrite(path, frames, fps=fps, macro_block_size=1)
            return path
        except ImportError:
            path = path.with_suffix(".gif")
            print(f"imageio-ffmpeg is not installed (pip install -e '.[video]'): writing {path} instead")
    imageio.mimwrite(path, frames, duration=1000.0 / fps, loop=0)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="dyngrasp/CatchHigh-v0", choices=list(dyngrasp_env.ENV_IDS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--randomization", default="none")
    p.add_argument("--video", type=Path, default=None, help="write an mp4 (or .gif) of the episode")
    p.add_argument("--fps", type=int, default=25, help="video frame rate (frames are subsampled to it)")
    args = p.parse_args(argv)
    get_task(args.env)
    env = gym.make(args.env, randomization=args.randomization,
                   render_mode="rgb_array" if args.video else None)
    obs, info = env.reset(seed=args.seed)
    every = max(1, round(env.unwrapped.metadata["render_fps"] / args.fps))
    frames = [env.render()] if args.video else []
    phases = [info["phase"]]
    for k in range(10_000):
        obs, reward, terminated, truncated, info = env.step(slide_under_action(env, info["time"]))
        phases.append(info["phase"])
        if args.video and (k + 1) % every == 0:
            frames.append(env.render())
        if terminated or truncated:
            break
    if args.video:
        frames.append(env.render())
    names = env.unwrapped.phase_names
    print(f"{args.env}  seed {args.seed}  randomization {args.randomization}")
    print(f"  phases reached : {' → '.join(names[i] for i in sorted(set(phases)))}")
    print(f"  outcome        : {'success' if info['is_success'] else 'failure: ' + FAILURES[info['failure']]}"
          f" after {info['time']:.2f} s")
    spin = f"{info['landing_spin']:.2f} rad/s" if info["landed"] else "did not land"
    print(f"  landing spin   : {spin} (soft below {env.unwrapped.soft_landing_tol} rad/s)")
    print(f"  peak force     : {info['peak_contact_force']:.1f} N")
    if args.video:
        path = write_video(frames, args.video, fps=args.fps)
        print(f"  video          : {path} ({len(frames)} frames)")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
