"""Shared test setup: off-screen rendering backend and small helpers."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
