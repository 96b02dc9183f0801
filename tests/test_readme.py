"""The README as a newcomer uses it (issue 36): its Python blocks run as written, in order, in a fresh
folder; its shell examples parse and (slow) run in order; step 1 installs without sudo on a root image,
updates apt first and takes the CPU torch wheel; the failure codes and the expert's ``info`` are
documented as the code has them."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from dyngrasp_env.envs.base import FAILURES

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def blocks(lang: str) -> list[str]:
    """The README's fenced code blocks of ``lang``, in order."""
    return re.findall(rf"^```{lang}\n(.*?)^```", README, flags=re.S | re.M)


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "egl", "OPENBLAS_NUM_THREADS": "1"}


def dyngrasp_lines() -> list[str]:
    """Every ``dyngrasp`` command of the README's shell blocks (comments removed)."""
    out = []
    for block in blocks("bash"):
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith("dyngrasp "):
                out.append(line)
    return out


def test_every_python_block_runs_as_written_alone_and_in_order(tmp_path):
    """Each block in a fresh process (so one that needs an earlier one's names fails), in README order,
    in one fresh folder: the second block failed with ``NameError: name 'gym' is not defined``."""
    py = blocks("python")
    assert len(py) >= 2
    for i, code in enumerate(py):
        r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_env(), capture_output=True,
                           text=True, timeout=600)
        assert r.returncode == 0, f"README python block {i + 1} failed:\n{code}\n{r.stderr[-3000:]}"


def test_every_shell_example_parses():
    """Each ``dyngrasp`` line of the README is a valid command line of the current parser."""
    from dyngrasp.cli import build_parser

    lines = dyngrasp_lines()
    assert len(lines) >= 7
    for line in lines:
        build_parser().parse_args(shlex.split(line)[1:])


def test_compare_only_reads_folders_an_earlier_example_writes():
    """``dyngrasp compare runs/expert runs/res*``: each folder it reads is an earlier line's ``--out``."""
    written: list[str] = []
    compared = 0
    for line in dyngrasp_lines():
        argv = shlex.split(line)
        if argv[1] == "compare":
            for path in argv[2:argv.index("--out")]:
                pattern = re.compile(re.escape(path).replace(r"\*", ".*") + "$")
                assert any(pattern.match(w) for w in written), f"nothing before `{line}` writes {path}"
                compared += 1
        if "--out" in argv:
            written.append(argv[argv.index("--out") + 1])
    assert compared


@pytest.mark.slow
def test_the_shell_examples_run_in_order(tmp_path):
    """The Examples block, in order in a fresh folder, with smaller numbers (2 episodes, 200 steps)."""
    (example,) = [b for b in blocks("bash") if b.lstrip().startswith("dyngrasp ")]
    script = re.sub(r"--episodes \d+", "--episodes 2", example)
    script = re.sub(r"--steps \d+", "--steps 200 --set eval.episodes=2", script)
    shim = f'dyngrasp() {{ "{sys.executable}" -m dyngrasp.cli "$@"; }}\nset -euo pipefail\n'
    env = {**_env(), "MINARI_DATASETS_PATH": str(tmp_path / "minari")}
    r = subprocess.run(["bash", "-c", shim + script], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=1200)
    assert r.returncode == 0, r.stderr[-4000:]
    assert (tmp_path / "out" / "plan.png").is_file()
    assert (tmp_path / "runs" / "compare" / "table.md").is_file()


def test_step_1_installs_on_a_root_image_updates_apt_and_takes_the_cpu_torch_wheel():
    step1 = blocks("bash")[0]
    install = [ln for ln in step1.splitlines() if "apt-get" in ln]
    assert install and not any(re.search(r"(^|[;&|]\s*)sudo\s", ln) for ln in install), install
    text = "\n".join(install)
    assert text.index("apt-get update") < text.index("apt-get install")
    assert "pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu" in step1


def test_the_failure_codes_are_all_documented():
    for code, name in enumerate(FAILURES):
        assert f"{code} {name}" in README, f"README's info section omits failure {code} {name}"


def test_what_the_expert_reads_from_info_is_documented():
    from expert.policy import PRIVILEGED_INFO

    assert "from obs alone" not in README
    for key in PRIVILEGED_INFO:
        assert f"`{key}`" in README.split("## Examples")[1].split("## Command line")[0], key


def test_the_test_command_works_after_the_readme_install(tmp_path):
    """Step 1 installs no optuna (the ``ray`` extra): its tests skip with a reason instead of 10 errors."""
    code = ("import sys; sys.modules['optuna'] = None; import pytest; "
            "sys.exit(pytest.main(['-q', '-rs', '-p', 'no:cacheprovider', 'tests/test_tune_expert.py']))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_env(), capture_output=True, text=True,
                       timeout=120)
    assert r.returncode in (0, 5), r.stdout[-3000:]  # 5: the module skipped whole, no test collected
    assert not re.search(r"\d+ errors?", r.stdout) and "skipped" in r.stdout and "Optuna" in r.stdout
