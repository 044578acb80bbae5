"""The docs: the site builds offline with warnings as errors (internal links included), the options
table covers every EnvOptions field, every Python example of the docs and the README runs, every
``maglev-bench`` command they show names options its ``--help`` has, and the ones that are quick
run with tiny settings (the rest are listed below with the reason they are not run)."""

import importlib.util
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md")) + [ROOT / "README.md"]
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.S | re.M)
BENCH = shutil.which("maglev-bench") or "maglev-bench"
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONPATH": ""}

# shell commands the docs show that this test does not run, by their start, and why
NOT_RUN = {
    "python3 -m venv": "the quickstart's install: .ci/run runs it in a fresh clone",
    ". .venv/bin/activate": "the quickstart: .ci/run runs it",
    ". .venv-latest/bin/activate": "the unpinned install of docs/development.md",
    "pip install": "installation: .ci/run and .ci/wheel_check.sh install the package",
    "python -m pytest": "the test suite itself",
    "ruff check": "the linter: .ci/run runs it",
    "mypy": "the type check: .ci/run runs it",
    "python .ci/freeze_constraints.py": "rewrites the committed known-good set: a maintainer's step",
    "export ": "sets an environment variable for the commands that follow",
    "ray start": "starts a Ray cluster's head; tests/test_ray_backend.py starts Ray itself",
    "maglev-bench reproduce": "the quickstart's main job: .ci/run runs it in full",
    "maglev-bench leaderboard": "a leaderboard run (the default one is the quickstart's, run by .ci/run; "
                                "with --agent or --executor ray minutes of episodes: tests/test_cli.py, "
                                "tests/test_ray_backend.py and tests/test_entries.py run small suites)",
    "maglev-bench verify": "needs a submitted entry file: tests/test_verify.py runs verify on real entries",
    "maglev-bench stress": "minutes of episodes: tests/test_stress.py runs it with tiny settings",
    "maglev-bench train": "minutes of training: tests/test_train.py runs tiny trainings",
    "maglev-bench sweep": "Ray Tune trainings: tests/test_sweep.py runs configs/sweeps/ppo-tiny.yaml",
    "maglev-bench sandbox": "its exit status says what this machine has: tests/test_sandbox.py runs it "
                            "with layers disabled and refused",
    "maglev-bench evaluate --agent runs/": "needs a policy you trained (the line above it)",
    "maglev-bench evaluate --agent mpc --scenario nonlinear-step --seeds 0-19 --executor ray":
        "starts Ray: tests/test_ray_backend.py runs --executor ray",
    "maglev-bench demo": "tests/test_cli.py runs it and checks its scores",
    "maglev-bench validation-score": "needs an exported policy and minutes of episodes: "
                                     "tests/test_train_batched.py runs it on a tiny config",
    "maglev-bench curves": "needs your training runs: tests/test_train_batched.py runs it on one",
    "maglev-bench seed-spread": "needs leaderboard folders: tests/test_webpage.py runs it on toy agents",
    "maglev-bench tune-pid": "minutes of JAX gradient descent: tests/test_jax_grad.py runs its functions",
    "python -m maglev_gym.speed.": "a speed benchmark (minutes); its module is checked to exist",
}
# what the commands that run get appended: a few steps per episode
TINY = ["--steps", "20"]


def _blocks(page: Path, langs: tuple[str, ...]) -> list[str]:
    return [m.group(2) for m in FENCE.finditer(page.read_text()) if m.group(1) in langs]


def _commands(page: Path) -> list[str]:
    """The shell commands of a page's bash blocks (comments dropped, ``&&`` chains split)."""
    out = []
    for block in _blocks(page, ("bash", "sh", "shell")):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("  #")[0].split(" # ")[0].strip()
            if line and not line.startswith("#"):
                out.extend(part.strip() for part in line.split("&&"))
    return out


def _help(sub: str, cache: dict[str, str] = {}) -> str:  # noqa: B006 (a cache on purpose)
    if sub not in cache:
        res = subprocess.run([BENCH, sub, "--help"], capture_output=True, text=True, env=ENV,
                             timeout=120)
        assert res.returncode == 0, f"maglev-bench {sub} --help: {res.stderr[-500:]}"
        cache[sub] = res.stdout
    return cache[sub]


# -- the build -----------------------------------------------------------------------------------
@pytest.mark.slow
def test_docs_build_with_warnings_as_errors(tmp_path):
    for module in ("sphinx", "furo", "myst_parser", "autodoc2"):
        pytest.importorskip(module, reason='the docs extra is not installed: pip install -e ".[docs]"')
    res = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "-d",
         str(tmp_path / "doctrees"), str(DOCS), str(tmp_path / "html")], capture_output=True,
        text=True, env=ENV, timeout=900, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-4000:]
    assert not (tmp_path / "html" / ".doctrees").exists()  # the pickles stay out of the site
    index = (tmp_path / "html" / "index.html").read_text()
    for page in ("getting-started", "environment", "agents", "agent-protocol", "leaderboard",
                 "verification", "stress", "training", "distributed", "physics", "changelog",
                 "research-log", "api"):
        assert f'href="{page}.html"' in index, page
    env_page = (tmp_path / "html" / "environment.html").read_text()
    from maglev_gym.envs.options import EnvOptions
    for name in EnvOptions.names():  # the generated table, one row per option
        assert f'<span class="pre">{name}</span>' in env_page, name
    api = tmp_path / "html" / "_api" / "maglev_gym" / "maglev_gym.envs.options.html"
    assert "UnknownOptionError" in api.read_text()


def test_options_table_rows_follow_envoptions():
    pytest.importorskip("sphinx")
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        from env_options import option_rows
    finally:
        sys.path.remove(str(DOCS / "_ext"))
    from maglev_gym.envs.options import EnvOptions

    rows = option_rows()
    assert [r[0] for r in rows] == EnvOptions.names()
    defaults = EnvOptions()
    for name, _typ, default, doc in rows:
        assert default == repr(getattr(defaults, name)) and len(doc) > 20, name


def test_readme_is_short_and_its_links_resolve():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if not target.startswith(("http://", "https://")):
            assert (ROOT / target).exists(), target


def test_every_doc_page_is_in_the_site():
    index = (DOCS / "index.md").read_text()
    for page in DOCS.glob("*.md"):
        if page.stem != "index":
            assert re.search(rf"^{re.escape(page.stem)}$", index, re.M), \
                f"{page.name} is in no toctree: add it to docs/index.md"


# -- the examples --------------------------------------------------------------------------------
PY_BLOCKS = [(p, i, b) for p in PAGES for i, b in enumerate(_blocks(p, ("python",)))]


@pytest.mark.slow
@pytest.mark.parametrize("page, index, source", PY_BLOCKS,
                         ids=[f"{p.name}:{i}" for p, i, _ in PY_BLOCKS])
def test_python_examples_run(page, index, source, tmp_path):
    """Each example runs alone, as a reader copies it: complete, with its imports."""
    for module in ("jax", "torchrl", "gymnax", "pettingzoo"):
        if re.search(rf"^\s*(import|from) {module}\b", source, re.M) or (
                module == "pettingzoo" and "parallel_env" in source):
            pytest.importorskip(module)
    # as `python -c`, as typed into an interpreter: the harness's spawned workers (workers=2)
    # then do not re-run the examples as a script's __main__ would
    code = "import torch\ntorch.set_num_threads(1)\n\n" + source
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV,
                         cwd=tmp_path, timeout=600)
    assert res.returncode == 0, f"{page.name}: {res.stderr[-3000:]}"


def _controller_module(page: Path) -> str | None:
    """The page's bring-your-own-controller class (the block defining ``MyPD``), as a module."""
    for block in _blocks(page, ("python",)):
        if "class MyPD" in block:
            return block
    return None


def _classify(cmd: str) -> str | None:
    for start, reason in NOT_RUN.items():
        if cmd.startswith(start):
            return reason
    return None


COMMANDS = [(p, c) for p in PAGES for c in _commands(p)]


@pytest.mark.parametrize("page, cmd", COMMANDS, ids=[f"{p.name}:{c[:60]}" for p, c in COMMANDS])
def test_shell_commands_agree_with_help_or_run(page, cmd, tmp_path):
    words = shlex.split(cmd)
    if words[0] == "maglev-bench":
        help_text = _help(words[1])
        for opt in (w.split("=")[0] for w in words[2:] if w.startswith("--")):
            assert re.search(rf"(^|[\s,\[]){re.escape(opt)}\b", help_text), \
                f"{page.name}: `{cmd}` uses {opt}, which `maglev-bench {words[1]} --help` does not list"
    elif cmd.startswith("python -m maglev_gym."):
        assert importlib.util.find_spec(words[2]) is not None, words[2]
    reason = _classify(cmd)
    if reason is not None:
        pytest.skip(f"not run: {reason}")
    assert words[0] == "maglev-bench" and words[1] == "evaluate", \
        f"{page.name}: `{cmd}` is neither run here nor listed in NOT_RUN with a reason"
    if "my_ctrl:" in cmd:  # the page's own controller, saved where the command runs
        module = _controller_module(page)
        assert module, f"{page.name} runs my_ctrl but defines no MyPD"
        (tmp_path / "my_ctrl.py").write_text(module)
    res = subprocess.run([BENCH, *words[1:], *TINY], capture_output=True, text=True, env=ENV,
                         cwd=tmp_path, timeout=300)
    assert res.returncode == 0, f"{page.name}: `{cmd}`: {res.stderr[-2000:]}"
    if "--json" in words:
        assert (tmp_path / words[words.index("--json") + 1]).is_file()
