"""Minari datasets: the one writer and loader of the project (``dyngrasp demos``, behaviour cloning).

A dataset is written with ``minari.create_dataset_from_buffers`` from ``EpisodeBuffer`` objects — Minari's
documented path that needs no jax (its ``DataCollector`` pulls ``minari[create]``, ≈0.5 GB) — under a
temporary root, and moved into place only when complete (:func:`write_dataset`), so an interrupted run
leaves nothing under the final id. The temporary root holds its writer's pid: a writer killed (SIGKILL,
power loss) before it could clean up leaves a ``.tmp-*`` folder, which :func:`remove_stale_tmp` removes
once that pid is gone. :func:`load_dataset` reads one back with clear errors for a missing or corrupt
dataset or one recorded with other spaces.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import uuid
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

_DATASET_ID = re.compile(r"^[A-Za-z0-9_.-]+(/[A-Za-z0-9_.-]+)*-v\d+$")


def datasets_root() -> Path:
    """Minari's datasets root (``MINARI_DATASETS_PATH`` or ``~/.minari/datasets``)."""
    return Path(os.environ.get("MINARI_DATASETS_PATH", Path.home() / ".minari" / "datasets"))


def check_dataset_id(dataset_id: str) -> None:
    if not _DATASET_ID.match(dataset_id):
        raise ValueError(
            f"invalid dataset id {dataset_id!r}: expected (namespace/)name-vN, "
            "e.g. dyngrasp/catch-low/expert-v0"
        )


TMP_PREFIX = ".tmp-"
WRITER_FILE = "writer.pid"


def _new_tmp_root(root: Path) -> Path:
    """A fresh temporary datasets root under ``root``, holding this writer's pid and host."""
    tmp = root / f"{TMP_PREFIX}{uuid.uuid4().hex}"
    tmp.mkdir(parents=True)
    (tmp / WRITER_FILE).write_text(f"{os.getpid()} {socket.gethostname()}\n")
    return tmp


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, another user's
        return True
    return True


def remove_stale_tmp(root: Path) -> tuple[list[Path], list[Path]]:
    """Remove the temporary folders under ``root`` whose writer (pid on this host) is gone.

    Returns ``(removed, unknown)``: ``unknown`` are folders whose writer cannot be told (no pid file: an
    older version's, or another host's on a shared disk); they are left in place and warned about."""
    removed, unknown = [], []
    if not root.is_dir():
        return removed, unknown
    for d in sorted(root.glob(f"{TMP_PREFIX}*")):
        if not d.is_dir():
            continue
        try:
            pid_text, host = (d / WRITER_FILE).read_text().split()
            pid = int(pid_text)
        except (OSError, ValueError):
            unknown.append(d)
            continue
        if host != socket.gethostname():
            unknown.append(d)
        elif not _pid_alive(pid):
            shutil.rmtree(d, ignore_errors=True)
            removed.append(d)
    if unknown:
        warnings.warn(f"temporary dataset folders of unknown writers left in place (remove them by hand if "
                      f"no dataset is being written): {', '.join(map(str, unknown))}", stacklevel=2)
    return removed, unknown


class DatasetExistsError(FileExistsError):
    """The dataset id is taken; ``overwrite=True`` (``dyngrasp demos --overwrite``) replaces it."""

    def __init__(self, dataset_id: str, path: Path, how: str = "pass overwrite=True") -> None:
        super().__init__(f"dataset {dataset_id!r} already exists at {path}; {how} to replace it")
        self.dataset_id, self.path = dataset_id, path

    def for_cli(self, flag: str = "--overwrite") -> DatasetExistsError:
        """The same error in a command line's words."""
        return DatasetExistsError(self.dataset_id, self.path, f"add {flag}")


def _move_into_place(tmp_root: Path, root: Path, dataset_id: str) -> None:
    """Move the finished dataset (and any missing namespace metadata) from ``tmp_root`` into ``root``."""
    parts = dataset_id.split("/")
    for depth in range(1, len(parts)):
        ns = Path(*parts[:depth])
        (root / ns).mkdir(parents=True, exist_ok=True)
        meta = tmp_root / ns / "namespace_metadata.json"
        if meta.exists() and not (root / ns / "namespace_metadata.json").exists():
            shutil.copy2(meta, root / ns / "namespace_metadata.json")
    os.replace(tmp_root / dataset_id, root / dataset_id)


def write_dataset(dataset_id: str, buffers: list, env: gym.Env, *, overwrite: bool = False,
                  **metadata: Any) -> Path:
    """Write ``buffers`` (Minari ``EpisodeBuffer`` objects) as dataset ``dataset_id`` of ``env`` under
    :func:`datasets_root`: under a temporary root first, moved into place when complete; ``metadata`` goes
    to ``minari.create_dataset_from_buffers`` (``eval_env``, ``algorithm_name``, ``author``, ...).
    Raises :class:`DatasetExistsError` if the id is taken and not ``overwrite``. Returns its folder."""
    import minari  # the demos extra (h5py and its stack): only when a dataset is written or read

    check_dataset_id(dataset_id)
    root = datasets_root()
    final = root / dataset_id
    if final.exists() and not overwrite:
        raise DatasetExistsError(dataset_id, final)
    tmp_root = _new_tmp_root(root)
    old = os.environ.get("MINARI_DATASETS_PATH")
    try:
        os.environ["MINARI_DATASETS_PATH"] = str(tmp_root)
        minari.create_dataset_from_buffers(dataset_id=dataset_id, buffer=buffers, env=env, **metadata)
        if final.exists():
            shutil.rmtree(final)
        _move_into_place(tmp_root, root, dataset_id)
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old
        shutil.rmtree(tmp_root, ignore_errors=True)
    return final


EPISODE_FIELDS = ("observations", "actions", "rewards", "terminations", "truncations")


def episode_differences(a: Any, b: Any) -> list[str]:
    """Where two Minari datasets' episodes differ (ids, arrays and infos, bit for bit); empty if nowhere."""
    if a.total_episodes != b.total_episodes:
        return [f"{a.total_episodes} episodes against {b.total_episodes}"]
    diffs = []
    for ea, eb in zip(a.iterate_episodes(), b.iterate_episodes(), strict=True):
        arrays = [(name, getattr(ea, name), getattr(eb, name)) for name in EPISODE_FIELDS]
        if ea.infos.keys() != eb.infos.keys():
            diffs.append(f"episode {ea.id}: info keys {sorted(ea.infos)} against {sorted(eb.infos)}")
        else:
            arrays += [(f"infos[{k!r}]", ea.infos[k], eb.infos[k]) for k in ea.infos]
        if ea.id != eb.id:
            diffs.append(f"episode {ea.id} against {eb.id}")
        diffs += [f"episode {ea.id}: {name}" for name, x, y in arrays
                  if np.shape(x) != np.shape(y) or not np.array_equal(x, y)]
    return diffs


def load_dataset(dataset_id: str, env_id: str | None = None, env: gym.Env | None = None):
    """``minari.load_dataset`` with clear errors: a missing dataset (``FileNotFoundError``, the local ones
    named), a corrupt one, or one whose observation or action space differs from ``env``'s (or that of a
    fresh ``env_id``; ``ValueError`` naming both). One recorded on another env id with the same spaces only
    warns (CatchLow and CatchHigh share spaces)."""
    import minari  # the demos extra (h5py and its stack): only when a dataset is written or read

    check_dataset_id(dataset_id)
    path = datasets_root() / dataset_id
    if not path.exists():
        local = sorted(minari.list_local_datasets()) if datasets_root().exists() else []
        raise FileNotFoundError(
            f"dataset {dataset_id!r} not found under {datasets_root()}; local datasets: {local or 'none'}"
        )
    try:
        ds = minari.load_dataset(dataset_id)
        for _ in ds.iterate_episodes():  # the metadata alone loads lazily: read one episode's data
            break
    except Exception as exc:  # minari/h5py raise many types for a damaged file
        raise ValueError(f"dataset {dataset_id!r} at {path} is corrupt or unreadable: {exc}") from exc
    check = env if env is not None else gym.make(env_id) if env_id is not None else None
    if check is not None:
        try:
            for name in ("observation_space", "action_space"):
                if getattr(ds, name) != getattr(check, name):
                    raise ValueError(
                        f"dataset {dataset_id!r} has {name} {getattr(ds, name)}, but {env_id or 'the env'} "
                        f"has {getattr(check, name)}: its {name.replace('_', ' ')} is another task's or env "
                        "version's"
                    )
        finally:
            if env is None:
                check.close()
        spec_id = getattr(ds.spec.env_spec, "id", None) if ds.spec.env_spec is not None else None
        if env_id is not None and spec_id is not None and spec_id != env_id:
            warnings.warn(f"dataset {dataset_id!r} was recorded on {spec_id}, used for {env_id}",
                          stacklevel=2)
    return ds
