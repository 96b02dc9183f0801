"""Off-screen rendering on a CPU-only machine (MuJoCo's EGL or OSMesa backend, Mesa's llvmpipe)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import dyngrasp_env  # noqa: F401


def _gl_available() -> str | None:
    try:
        import mujoco

        ctx = mujoco.GLContext(64, 64)
        ctx.make_current()
        ctx.free()
        return None
    except Exception as exc:  # noqa: BLE001 - any failure means no GL here
        return f"no off-screen OpenGL context ({type(exc).__name__}: {exc}); install libegl1 + Mesa"


_NO_GL = _gl_available()


@pytest.mark.skipif(_NO_GL is not None, reason=str(_NO_GL))
@pytest.mark.parametrize("env_id", ["dyngrasp/CatchLow-v0", "dyngrasp/GraspExp-v0"])
def test_rgb_array_frames_are_real_images_that_change(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=320, height=240)
    try:
        env.reset(seed=0)
        f0 = env.render()
        assert f0.dtype == np.uint8 and f0.shape == (240, 320, 3)
        assert f0.std() > 10.0  # not a constant frame
        a = np.zeros(env.action_space.shape, np.float32)
        a[0] = -0.5
        for _ in range(15):
            env.step(a)
        f1 = env.render()
        assert f1.shape == f0.shape
        assert np.abs(f1.astype(int) - f0.astype(int)).mean() > 0.5  # the scene moved on screen
    finally:
        env.close()
