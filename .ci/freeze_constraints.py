"""Write ``.ci/constraints.txt`` from the current virtual environment (``pip freeze``).

Run it from the repository root in a venv where the full CI install passed
(``python .ci/freeze_constraints.py``): the tools CI runs (linters, stubs, pytest and its
plugins) and the main dependencies come first, then gymnax and the packages of its imports
that ``.ci/run`` installs beside with ``--no-deps`` (gymnax 1.1.0 declares ``gymnasium<1.4``),
then the rest of what pip resolved. The committed results name the main dependencies'
versions in their ``run.json``.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

TOOLS = ("ruff", "mypy", "mypy-extensions", "types-pyyaml", "pytest", "hypothesis")
MAIN = ("numpy", "gymnasium", "scipy", "torch", "jax", "jaxlib", "stable-baselines3", "qpsolvers",
        "proxsuite", "daqp", "quadprog", "optax", "pyyaml", "jsonschema", "tqdm", "matplotlib")
# installed with --no-deps by .ci/run: gymnax, and what it and its wrappers import that the
# extras do not bring (flax for flax.struct, seaborn for its Pong)
BESIDE = ("gymnax", "flax", "seaborn")
OUT = Path(__file__).resolve().parent / "constraints.txt"


def canonical(name: str) -> str:
    """PEP 503 normalised project name."""
    return re.sub(r"[-_.]+", "-", name).lower()


def main() -> None:
    """Freeze this venv into the grouped constraints file."""
    frozen = subprocess.run([sys.executable, "-m", "pip", "freeze", "--exclude-editable"],
                            check=True, capture_output=True, text=True).stdout.splitlines()
    pins: dict[str, str] = {}
    for line in frozen:
        name, sep, version = line.partition("==")
        if sep and canonical(name) != "maglev-gym":
            pins[canonical(name)] = f"{canonical(name)}=={version.split('+')[0]}"
    missing = [n for n in (*TOOLS, *MAIN, *BESIDE) if n not in pins and not n.startswith("pytest-")]
    if missing:
        sys.exit(f"freeze_constraints: {missing} are not installed in this venv; install as .ci/run "
                 "does first (pip install -e '.[rl,dev,test,jax,docs,marl]', then pip install --no-deps "
                 f"{' '.join(BESIDE)})")
    tools = sorted(n for n in pins if n in TOOLS or n.startswith("pytest-"))
    main_ = sorted(n for n in pins if n in MAIN)
    beside = sorted(n for n in pins if n in BESIDE)
    rest = sorted(set(pins) - set(tools) - set(main_) - set(beside))
    lines = ["# CI's known-good set: pip -c .ci/constraints.txt (written by .ci/freeze_constraints.py)",
             "# the tools CI runs", *(pins[n] for n in tools),
             "# the main dependencies the committed results were made with", *(pins[n] for n in main_),
             "# installed beside with --no-deps by .ci/run (gymnax declares gymnasium<1.4)",
             *(pins[n] for n in beside),
             "# everything else pip resolved for the CI extras", *(pins[n] for n in rest)]
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT} ({len(pins)} pins)")


if __name__ == "__main__":
    main()
