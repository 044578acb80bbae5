"""Stored leaderboard entries: one agent's results on one suite as a versioned JSON file.

An entry (schema ``schema/entry-v1.schema.json``, ``SCHEMA_VERSION`` 1; the fields are listed in
the README, "Stored entries and submissions") holds the agent (label, SPEC, kind, hash), its
information tier, the suite (name, scenario lists, seeds, hash) and each scenario's hash, the
env version (``maglev_gym.__version__`` and ``ENV_VERSION``), package versions, the maglev-gym
commit, hardware, the creation time, one metric row per episode (the harness's rows) and, on
the paper scenarios, a downsampled gap trace. ``maglev-bench leaderboard`` keeps one file per
agent under ``<out>/entries/`` and re-runs an agent only when ``stale_reason`` says its stored
entry no longer matches (agent, suite, scenarios or env version); ``maglev-bench verify``
checks an outside one (``maglev_gym.benchmark.verification``).

Validation uses the ``jsonschema`` package on the shipped schema file, so the schema is written
once and is the validator; ``check_entry`` adds what a schema cannot say (the rows cover the
suite, the hashes agree with the content). A malformed entry raises ``EntryError``, one line
naming the field.
"""

from __future__ import annotations

import datetime
import functools
import hashlib
import importlib.util
import json
import re
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import maglev_gym
from maglev_gym.benchmark.agent_spec import AgentSpec
from maglev_gym.benchmark.harness import EpisodeTask, ProgressFactory, Row, Trace, run_episodes
from maglev_gym.benchmark.metrics import metric_names
from maglev_gym.benchmark.paper import LOADS
from maglev_gym.benchmark.scenarios import Scenario
from maglev_gym.common import files
from maglev_gym.common.errors import UserInputError, quote
from maglev_gym.common.paths import REPO_DIR

SCHEMA_VERSION = 1
"""The version of the entry schema (``schema/entry-v<N>.schema.json``)."""
ENV_VERSION = 1
"""The version of what produces an episode's metrics: the dynamics (``maglev_gym.dynamics``),
the env (``maglev_gym.envs``) and the harness's metrics. Bump it in any change that can move a
metric (an integrator, a parameter, a load, the reward or observation, a metric's definition):
every stored entry then becomes stale and is re-run, and outside entries made before it are
refused by ``maglev-bench verify``."""
SCHEMA_FILE = Path(__file__).resolve().parent / "schema" / f"entry-v{SCHEMA_VERSION}.schema.json"
PARTS = ("main", "robustness", "recovery", "rejection_curve")
"""The parts of a suite, each with its own rows."""
TRACE_SCENARIOS = tuple(LOADS.values())
"""The paper scenarios, whose gap trace an entry keeps (for the web page)."""
TRACE_EVERY_S = 0.02
"""Sample spacing of the stored gap traces [s] (every 20th control period)."""
ENTRIES_DIR = "entries"
"""The folder of the stored entries inside a leaderboard output folder."""


class EntryError(UserInputError):
    """A malformed or inconsistent entry file; the message names the field."""


def canonical_json(obj: Any) -> bytes:
    """``obj`` as compact JSON with sorted keys (tuples as lists): the bytes that are hashed."""
    return json.dumps(files.json_safe(obj), sort_keys=True, separators=(",", ":"),
                      ensure_ascii=True).encode()


def digest(*parts: bytes) -> str:
    """``sha256:<hex>`` of the parts, each length-prefixed (so the split is unambiguous)."""
    h = hashlib.sha256()
    for p in parts:
        h.update(len(p).to_bytes(8, "little"))
        h.update(p)
    return "sha256:" + h.hexdigest()


def scenario_hash(scenario: Scenario) -> str:
    """The hash of a scenario's options (the canonical JSON of ``as_dict`` without the free-text
    ``description``): the same settings give the same hash whatever file they came from."""
    fields = {k: v for k, v in scenario.as_dict().items() if k != "description"}
    return digest(canonical_json(fields))


def suite_block(name: str, parts: Mapping[str, Sequence[Scenario]], seeds: Sequence[int],
                curve_seeds: Sequence[int]) -> tuple[dict[str, Any], dict[str, str]]:
    """(the entry's ``suite`` field, its ``scenario_hashes``) for the scenarios of each part of
    ``PARTS`` and the seeds; the suite hash covers every scenario's name and hash and the seeds."""
    hashes = {s.name: scenario_hash(s) for p in PARTS for s in parts[p]}
    names = {p: [s.name for s in parts[p]] for p in PARTS}
    block = {"name": name, "hash": _suite_hash(names, hashes, seeds, curve_seeds),
             "scenarios": names["main"], "robustness": names["robustness"],
             "recovery": names["recovery"], "rejection_curve": names["rejection_curve"],
             "seeds": [int(s) for s in seeds], "curve_seeds": [int(s) for s in curve_seeds],
             "steps": {s.name: s.steps for p in PARTS for s in parts[p]}}
    return block, hashes


def _suite_hash(names: Mapping[str, Sequence[str]], hashes: Mapping[str, str],
                seeds: Sequence[int], curve_seeds: Sequence[int]) -> str:
    content = {p: [[n, hashes[n]] for n in names[p]] for p in PARTS}
    return digest(canonical_json({**content, "seeds": list(seeds), "curve_seeds": list(curve_seeds)}))


def part_names(suite: Mapping[str, Any]) -> dict[str, list[str]]:
    """The scenario names of each part of an entry's ``suite`` field."""
    return {"main": list(suite["scenarios"]), "robustness": list(suite["robustness"]),
            "recovery": list(suite["recovery"]), "rejection_curve": list(suite["rejection_curve"])}


def part_seeds(suite: Mapping[str, Any], part: str) -> list[int]:
    """The seeds the scenarios of ``part`` run with."""
    return list(suite["curve_seeds"] if part == "rejection_curve" else suite["seeds"])


def env_version() -> dict[str, Any]:
    """The env version of this installation: ``maglev_gym.__version__`` and ``ENV_VERSION``."""
    return {"maglev_gym": maglev_gym.__version__, "env": ENV_VERSION}


@functools.lru_cache(maxsize=1)
def git_commit() -> str | None:
    """The maglev-gym git commit of a clone (``git rev-parse HEAD``); None in a wheel install
    or without git."""
    if not (REPO_DIR / ".git").exists():
        return None
    try:
        out = subprocess.run(["git", "-C", str(REPO_DIR), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip()
    return commit if re.fullmatch(r"[0-9a-f]{40}", commit) else None


def _module_source(module: str) -> bytes:
    """The source bytes of ``module`` (found without running it; its parent packages are
    imported, as ``importlib.util.find_spec`` does)."""
    try:
        found = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        found = None
    if found is None or not found.origin or not Path(found.origin).is_file():
        raise UserInputError(f"cannot find the source of module {module!r} to hash the agent")
    return Path(found.origin).read_bytes()


def _config_parts(spec: str) -> list[bytes]:
    """A registered name or agent YAML: the YAML's bytes and its entry point's module source."""
    from maglev_gym.agents import registry  # the project's own registry (a name is resolved there)

    config, source = registry.resolve(spec)
    parts = [config.entry_point.encode()]
    if Path(source).is_file():
        parts.append(Path(source).read_bytes())
    return [*parts, _module_source(config.entry_point.partition(":")[0])]


POLICY_FILES = ("policy.json", "obs_normalization.json")
"""The files beside a policy's ``.zip`` that the ``sb3`` agent reads (with the zip itself)."""


def agent_hash(spec: AgentSpec) -> str:
    """sha256 of what defines the agent: a registered name or agent YAML, its YAML and the source
    of the module it names; an entry point ``module:Class``, its module's source (imports its
    parent packages: only for an agent the user asked to run); a policy folder or ``.zip``, the
    files the ``sb3`` agent reads (zip, ``policy.json``, ``obs_normalization.json``) and the
    ``sb3`` agent's own YAML and source; plus the overrides."""
    parts = [spec.kind.encode(), canonical_json(dict(spec.overrides))]
    if spec.kind == "entry_point":
        parts += [spec.spec.encode(), _module_source(spec.spec.partition(":")[0])]
    elif spec.kind == "sb3":
        path = Path(spec.spec)
        zip_path = path if path.suffix == ".zip" else path / "policy.zip"
        if not zip_path.is_file():
            raise UserInputError(f"no SB3 model file {str(zip_path)!r} to hash")
        parts += [zip_path.read_bytes()] + [
            (zip_path.parent / n).read_bytes() if (zip_path.parent / n).is_file() else b""
            for n in POLICY_FILES]
        parts += _config_parts("sb3")
    else:
        parts += _config_parts(spec.spec)
    return digest(*parts)


def downsample_trace(trace: Trace, seed: int, every_s: float = TRACE_EVERY_S) -> dict[str, Any]:
    """The gap trace of an entry (``every_s`` apart), in mm."""
    t = np.asarray(trace.time_s)
    stride = max(1, int(round(every_s / float(t[1] - t[0])))) if t.size > 1 else 1
    return {"seed": int(seed), "every_s": every_s, "time_s": t[::stride].tolist(),
            "gap_mm": (np.asarray(trace.gap_m)[::stride] * 1e3).tolist()}


def now_utc() -> str:
    """The current time, ISO 8601 UTC, to the second."""
    return datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat()


def make_entry(spec: AgentSpec, agent_hash_: str, suite: dict[str, Any],
               scenario_hashes: dict[str, str], rows: Mapping[str, list[Row]],
               traces: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    """A new entry for ``spec``'s episodes (``rows`` per part of ``PARTS``)."""
    all_rows = [r for p in PARTS for r in rows[p]]
    return files.json_safe({
        "schema_version": SCHEMA_VERSION, "label": spec.label,
        "agent": {"spec": spec.spec, "kind": spec.kind, "hash": agent_hash_,
                  "overrides": dict(spec.overrides)},
        "information": all_rows[0]["information"] if all_rows else "unknown",
        "suite": suite, "scenario_hashes": scenario_hashes, "env_version": env_version(),
        "versions": files.versions(), "commit": git_commit(), "hardware": files.hardware(),
        "created": now_utc(), "rows": {p: list(rows[p]) for p in PARTS}, "traces": dict(traces),
        "verification": None})


def stale_reason(entry: Mapping[str, Any], agent_hash_: str, suite: Mapping[str, Any],
                 scenario_hashes: Mapping[str, str]) -> str | None:
    """Why a stored entry cannot be reused for this run (None if it can)."""
    if entry["agent"]["hash"] != agent_hash_:
        return "agent changed"
    if entry["env_version"] != env_version():
        return f"env version changed ({entry['env_version']} -> {env_version()})"
    if dict(entry["scenario_hashes"]) != dict(scenario_hashes):
        return "scenarios changed"
    if entry["suite"]["hash"] != suite["hash"]:
        return "suite changed"
    return None


def entry_filename(label: str) -> str:
    """The file of an agent's entry: its label with characters outside ``[A-Za-z0-9._-]``
    replaced by ``_`` (``toy:PID`` -> ``toy_PID.json``)."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", label).lstrip(".") + ".json"


def entry_path(folder: str | Path, label: str) -> Path:
    """Where the entry of ``label`` lives in an entries folder."""
    return Path(folder) / entry_filename(label)


def write_entry(folder: str | Path, entry: Mapping[str, Any]) -> Path:
    """Write ``entry`` atomically as ``<folder>/<label>.json``."""
    return files.atomic_write_json(entry_path(folder, entry["label"]), files.json_safe(entry))


@functools.lru_cache(maxsize=1)
def _validator() -> Any:
    import jsonschema

    schema = json.loads(SCHEMA_FILE.read_text())
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def _where(path: Sequence[Any]) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else (f".{p}" if i else str(p))
                   for i, p in enumerate(path)) or "(top level)"


def check_schema(entry: Any, source: str) -> dict[str, Any]:
    """``entry`` if it matches the schema, else ``EntryError`` naming the first bad field (the
    schema version is checked first, so an entry of another version says so)."""
    if not isinstance(entry, dict):
        raise EntryError(f"{source}: an entry must be a JSON object, got {type(entry).__name__}")
    if entry.get("schema_version") != SCHEMA_VERSION:
        raise EntryError(f"{source}: field 'schema_version' must be {SCHEMA_VERSION}, got "
                         f"{quote(entry.get('schema_version'))}")
    import jsonschema

    error = jsonschema.exceptions.best_match(_validator().iter_errors(entry))
    if error is not None:
        field = _where(list(error.absolute_path))
        message = " ".join(error.message.split())
        raise EntryError(f"{source}: field '{field}': {message[:300]}")
    return entry


def check_entry(entry: Any, source: str) -> dict[str, Any]:
    """``entry`` validated against the schema (``check_schema``) and for consistency: each part's
    rows are the part's scenarios x seeds once each, of this agent, with every metric the harness
    writes; the scenario hashes cover the suite; the suite hash matches its content."""
    entry = check_schema(entry, source)
    suite, hashes = entry["suite"], entry["scenario_hashes"]
    names = part_names(suite)
    wanted = sorted({n for p in PARTS for n in names[p]})
    for what, mapping in (("scenario_hashes", hashes), ("suite.steps", suite["steps"])):
        if sorted(mapping) != wanted:
            raise EntryError(f"{source}: field '{what}' must name the suite's scenarios "
                             f"{wanted}, got {sorted(mapping)}")
    if _suite_hash(names, hashes, suite["seeds"], suite["curve_seeds"]) != suite["hash"]:
        raise EntryError(f"{source}: field 'suite.hash' does not match the suite's scenarios, "
                         "hashes and seeds")
    metrics = metric_names()
    for part in PARTS:
        rows = entry["rows"][part]
        want = sorted((n, s) for n in names[part] for s in part_seeds(suite, part))
        got = sorted((r["scenario"], r["seed"]) for r in rows)
        if got != want:
            raise EntryError(f"{source}: field 'rows.{part}' must hold one row per scenario and "
                             f"seed of the suite ({len(want)}), got {len(got)} that do not match")
        for i, r in enumerate(rows):
            if r["agent"] != entry["label"]:
                raise EntryError(f"{source}: field 'rows.{part}[{i}].agent' must be the label "
                                 f"{entry['label']!r}, got {quote(r['agent'])}")
            if r["information"] != entry["information"]:
                raise EntryError(f"{source}: field 'rows.{part}[{i}].information' must be the "
                                 f"entry's {entry['information']!r}, got {quote(r['information'])}")
            missing = [m for m in metrics if m not in r]
            if missing:
                raise EntryError(f"{source}: field 'rows.{part}[{i}]' lacks metric(s) {missing}")
    return entry


def load_entry(path: str | Path) -> dict[str, Any]:
    """Read and validate an entry file (``check_entry``); ``EntryError`` if it is unreadable,
    not JSON or malformed."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise EntryError(f"{path}: cannot read the entry ({getattr(exc, 'strerror', None) or exc})"
                         ) from None
    try:
        data = json.loads(text, parse_constant=_no_constant)
    except ValueError as exc:
        raise EntryError(f"{path}: not valid JSON ({exc})") from None
    return check_entry(data, str(path))


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


def stored_entries(folder: str | Path) -> dict[str, dict[str, Any]]:
    """The valid entries of an entries folder by label (malformed files are left out: the
    leaderboard re-runs its own agents and only includes verified outside entries)."""
    out: dict[str, dict[str, Any]] = {}
    for p in sorted(Path(folder).glob("*.json")) if Path(folder).is_dir() else []:
        try:
            entry = load_entry(p)
        except EntryError:
            continue
        if p.name == entry_filename(entry["label"]):
            out[entry["label"]] = entry
    return out


def is_verified(entry: Mapping[str, Any]) -> bool:
    """True if ``maglev-bench verify --accept`` stored the entry."""
    v = entry.get("verification")
    return bool(v and v.get("verified"))


@dataclass
class Collected:
    """The entries of a leaderboard run by label, and for each how it was obtained."""

    entries: dict[str, dict[str, Any]] = field(default_factory=dict)
    status: dict[str, str] = field(default_factory=dict)
    fresh: list[str] = field(default_factory=list)
    """The labels whose entries this run computed (to be stored)."""


def collect_entries(specs: Sequence[AgentSpec], parts: Mapping[str, Sequence[Scenario]],
                    suite: dict[str, Any], scenario_hashes: dict[str, str],
                    stored: Mapping[str, Mapping[str, Any]], *, rerun: bool = False,
                    workers: int | None = None, progress: ProgressFactory | None = None,
                    backend: str = "local", address: str | None = None) -> Collected:
    """Each agent's entry: the stored one when ``stale_reason`` finds nothing changed (and not
    ``rerun``), else a new one from its episodes (all agents to re-run share one pool of
    ``workers``, on ``backend``: see ``run_episodes``). The paper scenarios' first-seed episodes
    keep their trace."""
    out = Collected()
    todo: list[tuple[AgentSpec, str]] = []
    for spec in specs:
        h = agent_hash(spec)
        old = stored.get(spec.label)
        reason = ("--rerun" if rerun else "missing" if old is None
                  else stale_reason(old, h, suite, scenario_hashes))
        if reason is None and old is not None:
            out.entries[spec.label] = dict(old)
            out.status[spec.label] = f"reused (created {old['created']})"
        else:
            todo.append((spec, h))
            out.status[spec.label] = f"re-run ({reason})"
    trace_seed = suite["seeds"][0] if suite["seeds"] else None
    tasks = [EpisodeTask(spec.label, spec, sc, seed,
                         keep_trace=part == "main" and sc.name in TRACE_SCENARIOS and seed == trace_seed)
             for spec, _ in todo for part in PARTS for sc in parts[part]
             for seed in part_seeds(suite, part)]
    results = run_episodes(tasks, workers, progress(len(tasks)) if progress and tasks else None,
                           backend, address)
    i = 0
    for spec, h in todo:
        rows: dict[str, list[Row]] = {}
        traces: dict[str, dict[str, Any]] = {}
        for part in PARTS:
            rows[part] = []
            for _sc in parts[part]:
                for _seed in part_seeds(suite, part):
                    result, task = results[i], tasks[i]
                    i += 1
                    rows[part].append(result.row)
                    if result.trace is not None:
                        traces[task.scenario.name] = downsample_trace(result.trace, task.seed)
        out.entries[spec.label] = make_entry(spec, h, suite, scenario_hashes, rows, traces)
        out.fresh.append(spec.label)
    return out
