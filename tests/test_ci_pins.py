"""CI installs from a pinned known-good set: ``.ci/constraints.txt`` pins the tools and the main
dependencies exactly, every pin lies inside the library's own ranges, and ``.ci/run`` uses it."""

import re
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python 3.11+
packaging = pytest.importorskip("packaging.requirements")
from packaging.requirements import Requirement  # noqa: E402
from packaging.utils import canonicalize_name  # noqa: E402
from packaging.version import Version  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TOOLS = ("ruff", "mypy", "types-pyyaml", "pytest", "hypothesis")
MAIN = ("numpy", "gymnasium", "scipy", "torch", "jax", "stable-baselines3", "qpsolvers", "proxsuite")


def _pins() -> dict[str, Version]:
    pins = {}
    for line in (ROOT / ".ci" / "constraints.txt").read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        req = Requirement(line)
        (spec,) = req.specifier
        assert spec.operator == "==", f"{line!r} is not an exact pin"
        name = canonicalize_name(req.name)
        assert name not in pins, f"{name} pinned twice"
        pins[name] = Version(spec.version)
    return pins


def test_tools_and_main_dependencies_are_pinned():
    pins = _pins()
    missing = [n for n in (*TOOLS, *MAIN) if n not in pins]
    assert not missing, f"not pinned in .ci/constraints.txt: {missing}"


def test_pins_satisfy_the_library_ranges():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    requirements = list(project["dependencies"])
    for extra in ("rl", "dev", "test", "jax", "docs"):
        requirements += project["optional-dependencies"][extra]
    pins = _pins()
    outside = []
    for text in requirements:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        if name in pins and not req.specifier.contains(pins[name], prereleases=True):
            outside.append(f"{name}=={pins[name]} vs {req.specifier}")
    assert not outside, f"pins outside pyproject's ranges: {outside}"


def test_ci_installs_with_the_constraints_and_logs_versions():
    run = (ROOT / ".ci" / "run").read_text()
    installs = [line for line in run.splitlines() if re.search(r"\bpip install\b", line)]
    assert installs and all(" -c .ci/constraints.txt " in line for line in installs)
    assert 'PIP_CONSTRAINT="$PWD/.ci/constraints.txt"' in run  # the wheel check's pip too
    assert "pip freeze" in run


def test_ci_installs_gymnax_beside_with_every_package_pinned():
    """gymnax declares gymnasium<1.4: .ci/run installs it and its needed imports with --no-deps,
    each pinned, the same list .ci/freeze_constraints.py groups."""
    run = (ROOT / ".ci" / "run").read_text()
    (line,) = [x for x in run.splitlines() if re.search(r"\bpip install\b.*--no-deps", x)]
    words = line.split()
    names = sorted(canonicalize_name(w) for w in words[words.index("--no-deps") + 1:])
    assert "gymnax" in names and all(n in _pins() for n in names), names
    freeze = (ROOT / ".ci" / "freeze_constraints.py").read_text()
    beside = re.search(r"^BESIDE = \(([^)]*)\)", freeze, re.M)
    assert beside and sorted(re.findall(r'"([^"]+)"', beside.group(1))) == names
