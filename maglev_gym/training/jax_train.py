"""``maglev-bench train --trainer jax``: run ``training.jax_ppo`` in chunks, K seeds at once.

A run folder holds ``run.json`` (command, config, versions, hardware), ``config.yaml``,
``progress.json`` (per chunk: updates, env steps, wall time, each seed's mean reward per step,
windowed return and validation score), ``checkpoints/state.npz`` (the whole training state of every seed after
the last chunk, arrays only) with ``checkpoints/state.json`` (what ``--resume`` needs besides),
and the exported policies: one seed, the run folder itself is the policy folder; K seeds,
``seed-<s>/`` each. Each seed exports the chunk whose policy scored best on the validation
envs (never a leaderboard scenario): ``validation_backend: jax`` scores every seed in one
compiled program (``training.jax_validation``, compiled in a thread during the first chunks),
``numpy`` through the SB3 recipes' ``training.validation``; ``<policy>/last/`` holds the last
validated candidate. Exports are weights only
(``agents.npz_policy``) and run through the ``sb3`` agent's numpy actor.

CPU threads: XLA's CPU backend sizes its thread pool from the machine; set
``XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"`` before the
first JAX import for one thread (``docs/jax-training.md``).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from maglev_gym.common.config import ConfigError
from maglev_gym.common.errors import UserInputError
from maglev_gym.common.files import atomic_write_json, atomic_write_text, write_run_record
from maglev_gym.common.paths import claim_run_folder
from maglev_gym.training.jax_config import JaxTrainConfig

CHECKPOINT = Path("checkpoints") / "state.npz"
CHECKPOINT_META = Path("checkpoints") / "state.json"
PROGRESS = "progress.json"
MAX_LEAVES = 4096
"""The most arrays a checkpoint may hold (a 3-variant config's state has some 100)."""


_PROGRAMS: dict[str, tuple[Any, Any, Any]] = {}
"""(envs, jitted init, jitted chunk) per config (its JSON): calls of one process on one config reuse the
compiled program (the tests; a library caller's repeated runs)."""


def program_key(config: JaxTrainConfig) -> str:
    """The compiled programs' cache key of ``config``: its fields but the validation backend."""
    return json.dumps({**dataclasses.asdict(config), "validation_backend": None}, sort_keys=True)


def programs(config: JaxTrainConfig) -> tuple[Any, Any, Any]:
    """The training envs, the jitted init and the jitted, seed-vmapped chunk of ``config`` (cached)."""
    from maglev_gym.training import jax_ppo

    key = program_key(config)
    if key not in _PROGRAMS:
        try:
            envs = jax_ppo.Envs(config)
        except ValueError as exc:
            raise ConfigError(f"training env: {exc}") from None
        _PROGRAMS[key] = (envs, jax_ppo.compiled_init(config, envs),
                          jax_ppo.compiled_chunk(config, envs))
    return _PROGRAMS[key]


_INITS: dict[str, Any] = {}
"""The jitted init per config."""
_STARTED: dict[tuple[str, int], Any] = {}
"""The compiled chunk per (config, seed count)."""


def start_training(config: JaxTrainConfig, seeds: list[int]) -> tuple[Any, Any, Any]:
    """(envs, the seeds' fresh states, the compiled chunk): the init program and the chunk
    program compile at the same time (the chunk in a thread, from the states' shapes), so the
    reset's compilation does not add to the chunk's."""
    import concurrent.futures

    import jax
    import jax.numpy as jnp

    from maglev_gym.training import jax_ppo

    envs, _, step = programs(config)
    name = program_key(config)
    init = _INITS.setdefault(name, jax_ppo.jitted_init(config, envs))
    keys = jnp.asarray(seeds, jnp.uint32)
    key = (name, len(seeds))
    with envs.scope():
        shapes = jax.eval_shape(init, keys)

    def compile_chunk() -> Any:
        with envs.scope():
            return step.lower(shapes).compile()

    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        future = pool.submit(compile_chunk) if key not in _STARTED else None
        with envs.scope():
            states = init(keys)
        if future is not None:
            _STARTED[key] = future.result()
    return envs, states, _STARTED[key]


def seed_folder(out: Path, seeds: list[int], seed: int) -> Path:
    """Where seed ``seed``'s policy is exported: the run folder (one seed) or ``seed-<s>/``."""
    return out if len(seeds) == 1 else out / f"seed-{seed}"


def prepare_folder(out: Path, resume: bool, force: bool) -> None:
    """Refuse an existing run folder unless ``resume`` or ``force`` (which empties a run folder
    this tool wrote: one holding ``run.json``, or an empty one)."""
    if resume:
        if not (out / CHECKPOINT_META).is_file():
            raise UserInputError(f"--resume: {out} holds no checkpoint ({CHECKPOINT_META}) to "
                                 "continue from")
        return
    claim_run_folder(out, force)


def _flatten(states: Any) -> tuple[list[np.ndarray], Any]:
    import jax

    leaves, treedef = jax.tree_util.tree_flatten(states)
    return [np.asarray(x) for x in leaves], treedef


def save_checkpoint(out: Path, states: Any, meta: dict[str, Any]) -> None:
    """The stacked states as ``state.npz`` (arrays ``leaf_00000``, ...), then ``state.json``."""
    from maglev_gym.agents.npz_policy import write_npz

    leaves, _ = _flatten(states)
    write_npz(out / CHECKPOINT, {f"leaf_{i:05d}": a for i, a in enumerate(leaves)})
    atomic_write_json(out / CHECKPOINT_META, meta)


def load_checkpoint(out: Path, like: Any) -> tuple[Any, dict[str, Any]]:
    """The checkpointed states (shaped as ``like``, a fresh state of the same config and
    seeds) and their metadata; a checkpoint of another config is refused in one line."""
    import jax
    import jax.numpy as jnp

    from maglev_gym.agents.npz_policy import read_npz

    meta = json.loads((out / CHECKPOINT_META).read_text())
    arrays = read_npz(out / CHECKPOINT, "training checkpoint", out, max_members=MAX_LEAVES)
    leaves, treedef = _flatten(like)
    saved = [arrays.get(f"leaf_{i:05d}") for i in range(len(leaves))]
    if len(arrays) != len(leaves) or any(s is None or s.shape != x.shape or s.dtype != x.dtype
                                         for s, x in zip(saved, leaves)):
        raise UserInputError(f"--resume: {out / CHECKPOINT} does not fit this config and these "
                             "seeds (another run's checkpoint?)")
    return jax.tree_util.tree_unflatten(treedef, [jnp.asarray(s) for s in saved]), meta


def export_policy(folder: Path, params: Any, stats: Any, config: JaxTrainConfig,
                  record: dict[str, Any]) -> Path:
    """One seed's policy (numpy params and statistics) as a weights-only policy folder."""
    from maglev_gym.agents.npz_policy import write_policy_folder
    from maglev_gym.training.jax_ppo import RMS_EPSILON

    description = {"algo": "ppo", "observation_names": list(config.observation_names),
                   "net_arch": list(config.net_arch), "activation": config.activation,
                   "backend": "jax"}
    norm = ({"norm_obs": True, "mean": np.asarray(stats.mean, np.float64).tolist(),
             "var": np.asarray(stats.var, np.float64).tolist(), "clip_obs": config.clip_obs,
             "epsilon": RMS_EPSILON} if config.norm_obs else {"norm_obs": False})
    return write_policy_folder(folder, list(params["actor"]), description, norm, record)


class NumpyScorer:
    """``validation_backend: numpy``: each seed's exported folder through the ``sb3`` agent's
    numpy actor in the numpy validation envs (``training.validation``), one seed after another."""

    def __init__(self, config: JaxTrainConfig) -> None:
        """The batched numpy validation env of ``config``."""
        from maglev_gym.training.validation import make_validation_env

        self.config = config
        self.env = make_validation_env(config)

    def __call__(self, states: Any, folders: list[Path]) -> list[dict[str, Any]]:
        """Each seed's ``validation_score`` dict (its policy exported in ``folders``)."""
        from maglev_gym.training.validation import policy_folder_act, validation_score

        return [validation_score(policy_folder_act(f, self.config), self.config, self.env)
                for f in folders]

    def close(self) -> None:
        """Close the validation env."""
        self.env.close()


_VALIDATIONS: dict[tuple[str, int], tuple[Any, Any, Any]] = {}
"""(JaxValidation, its episode draws, the compiled program) per (config, seed count)."""


class JaxScorer:
    """``validation_backend: jax``: every seed at once in ``training.jax_validation``'s compiled
    program, which ``start`` compiles in a thread while the first chunks train (``wait_s``: how
    long the first validation waited for it; ``compile_s``: how long the draws and compilation
    took in the thread)."""

    def __init__(self, config: JaxTrainConfig, n_seeds: int) -> None:
        """Build the validation envs (``ConfigError`` for one the JAX backend refuses)."""
        import concurrent.futures

        from maglev_gym.training.jax_validation import JaxValidation

        self.config, self.n_seeds = config, n_seeds
        self.key = (program_key(config), n_seeds)
        self.compile_s = self.wait_s = 0.0
        self._pool = concurrent.futures.ThreadPoolExecutor(1)
        self._future: Any = None
        self._validation: Any = None
        if self.key not in _VALIDATIONS:
            try:
                self._validation = JaxValidation(config)
            except ValueError as exc:
                raise ConfigError(f"validation env: {exc}") from None

    def start(self) -> None:
        """Start drawing the episodes and compiling in the thread (cached per config and seed
        count). Called after the training program compiled: beside that compilation (two
        already, on a 2-core machine) it slowed both (``docs/jax-training.md``)."""
        if self._validation is not None and self._future is None:
            self._future = self._pool.submit(self._prepare, self._validation, self.config,
                                             self.n_seeds)

    def _prepare(self, validation: Any, config: JaxTrainConfig, n_seeds: int) -> None:
        import jax
        import jax.numpy as jnp

        t = time.perf_counter()
        n_obs = len(config.observation_names)
        sizes = [n_obs, *config.net_arch, 1]
        f32 = jnp.float32
        actor = [(jax.ShapeDtypeStruct((n_seeds, a, b), f32), jax.ShapeDtypeStruct((n_seeds, b), f32))
                 for a, b in zip(sizes[:-1], sizes[1:])]
        stats = jax.ShapeDtypeStruct((n_seeds, n_obs), f32)
        inputs = validation.inputs()
        _VALIDATIONS[self.key] = (validation, inputs,
                                  validation.compile_program(actor, stats, stats, inputs))
        self.compile_s = time.perf_counter() - t

    def __call__(self, states: Any, folders: list[Path]) -> list[dict[str, Any]]:
        """Each seed's ``validation_score`` dict, all seeds in one call."""
        from maglev_gym.training.jax_validation import summarize

        self.start()
        if self._future is not None:
            t = time.perf_counter()
            self._future.result()
            self._future = None
            self.wait_s = time.perf_counter() - t
        validation, inputs, program = _VALIDATIONS[self.key]
        result = program(states.params["actor"], states.stats.mean, states.stats.var, inputs)
        return summarize(result, len(validation.groups))

    def close(self) -> None:
        """Let the compiling thread end (a compilation under way finishes in the background)."""
        self._pool.shutdown(wait=False, cancel_futures=True)


class Validator:
    """Scores each seed's current policy on the validation envs (never a leaderboard scenario)
    with the config's ``validation_backend``; keeps each seed's best and exports it."""

    def __init__(self, config: JaxTrainConfig, out: Path, seeds: list[int],
                 best: dict[str, Any] | None = None) -> None:
        """The scorer of ``config``'s backend; ``best`` from a checkpoint's metadata."""
        self.config, self.out, self.seeds = config, out, seeds
        self.scorer: Any = (JaxScorer(config, len(seeds)) if config.validation_backend == "jax"
                            else NumpyScorer(config))
        self.best: dict[str, Any] = dict(best or {})

    def start(self) -> None:
        """Start preparing the scorer in the background where it needs it (``JaxScorer``)."""
        if isinstance(self.scorer, JaxScorer):
            self.scorer.start()

    def __call__(self, states: Any, record: dict[str, Any]) -> list[dict[str, Any]]:
        """Validate every seed (each exported to ``<policy>/last/``), export the new bests."""
        from maglev_gym.training.jax_ppo import seed_slice, to_numpy

        host = [to_numpy(seed_slice(states, i)) for i in range(len(self.seeds))]
        folders = [seed_folder(self.out, self.seeds, seed) for seed in self.seeds]
        records = [{**record, "seed": seed} for seed in self.seeds]
        for s, folder, rec in zip(host, folders, records):
            export_policy(folder / "last", s.params, s.stats, self.config, rec)
        results = self.scorer(states, [f / "last" for f in folders])
        for seed, s, folder, rec, result in zip(self.seeds, host, folders, records, results):
            rec["validation"] = result
            best = self.best.get(str(seed))
            if best is None or result["score"] < best["score"]:
                self.best[str(seed)] = {"score": result["score"], "updates": record["updates"]}
                export_policy(folder, s.params, s.stats, self.config, rec)
        return results

    def close(self) -> None:
        """Close the scorer."""
        self.scorer.close()


def train_jax(config: JaxTrainConfig, out: str | Path, n_seeds: int = 1, resume: bool = False,
              force: bool = False, progress: bool = True, argv: list[str] | None = None,
              stop_after_chunks: int | None = None) -> dict[str, Any]:
    """Train seeds ``config.seed .. config.seed + n_seeds - 1`` together; return the record
    (also ``training.json`` beside the policies). ``stop_after_chunks``: end after that many
    chunks of this call (tests: a run cut short, then resumed)."""
    import jax
    from tqdm import tqdm

    out = Path(out)
    seeds = list(range(config.seed, config.seed + n_seeds))
    prepare_folder(out, resume, force)
    config_dict = dataclasses.asdict(config)
    if resume:
        saved = yaml.safe_load((out / "config.yaml").read_text())
        if saved != json.loads(json.dumps(config_dict)):
            raise UserInputError(f"--resume: the config differs from the run's {out / 'config.yaml'}")
    else:
        out.mkdir(parents=True, exist_ok=True)
        write_run_record(out, {**config_dict, "n_seeds": n_seeds}, argv)
        atomic_write_text(out / "config.yaml", yaml.safe_dump(config_dict, sort_keys=False))
    start = time.perf_counter()
    validator = Validator(config, out, seeds)
    try:
        envs, states, step_chunk = start_training(config, seeds)
    except BaseException:
        validator.close()
        raise
    setup_s = time.perf_counter() - start
    validator.start()  # (the JAX validation compiles in a thread while the first chunks train)
    n_chunks = -(-config.n_updates // config.updates_per_chunk)
    with envs.scope():
        meta: dict[str, Any] = {"chunks": 0, "wall_s": 0.0, "best": {}, "history": []}
        if resume:
            states, meta = load_checkpoint(out, states)
        validator.best = dict(meta["best"])
        history: list[dict[str, Any]] = list(meta["history"])
        wall0 = float(meta["wall_s"])
        done = int(meta["chunks"])
        bar = tqdm(total=n_chunks * config.updates_per_chunk, initial=done * config.updates_per_chunk,
                   unit="update", disable=not progress, desc=f"ppo-jax x{n_seeds}")
        loop_s = 0.0
        val_s = float(meta.get("validation_s", 0.0))
        try:
            ran = 0
            while done < n_chunks and (stop_after_chunks is None or ran < stop_after_chunks):
                t = time.perf_counter()
                states, metrics = step_chunk(states)
                jax.block_until_ready(states)
                chunk_s = time.perf_counter() - t
                loop_s += chunk_s
                done += 1
                ran += 1
                updates = done * config.updates_per_chunk
                window = np.asarray(metrics["windowed_return"])[:, -1].tolist()
                window_steps = min(updates, config.window_updates) * config.n_steps
                bar.set_postfix_str(f"return of the last {window_steps} steps "
                                    + ", ".join(f"{w:.1f}" for w in window), refresh=False)
                bar.update(config.updates_per_chunk)
                row: dict[str, Any] = {
                    "chunk": done, "updates": updates, "timesteps": updates * config.batch_steps,
                    "chunk_s": chunk_s,
                    "reward_per_step": np.asarray(metrics["reward_per_step"])[:, -1].tolist(),
                    "windowed_return": window, "return_window_steps": window_steps,
                    "log_std": np.asarray(metrics["log_std"])[:, -1].tolist()}
                if done % config.eval_every_chunks == 0 or done == n_chunks:
                    rec = {"backend": "jax", "algo": "ppo", "config": config_dict,
                           "updates": updates, "timesteps": row["timesteps"],
                           "wall_time_s": wall0 + time.perf_counter() - start,
                           "observation_names": list(config.observation_names)}
                    t_val = time.perf_counter()
                    scores = validator(states, rec)
                    row["validation_s"] = time.perf_counter() - t_val
                    val_s += row["validation_s"]
                    row["validation"] = [r["score"] for r in scores]
                    row["validation_failures"] = [r["failures"] for r in scores]
                    shown = ", ".join(f"{s}: {r['score']:.3f} mm" for s, r in zip(seeds, scores))
                    bar.write(f"updates {updates}: validation {shown}", file=sys.stderr)
                row["wall_s"] = wall0 + time.perf_counter() - start
                history.append(row)
                meta = {"chunks": done, "wall_s": row["wall_s"], "validation_s": val_s,
                        "best": validator.best, "history": history}
                save_checkpoint(out, states, meta)
                atomic_write_json(out / PROGRESS, history)
        finally:
            bar.close()
            validator.close()
    wall = wall0 + time.perf_counter() - start
    record = {"backend": "jax", "algo": "ppo", "seeds": seeds, "config": config_dict,
              "chunks": done, "complete": done >= n_chunks,
              "timesteps_per_seed": done * config.updates_per_chunk * config.batch_steps,
              "wall_time_s": wall, "setup_and_compile_s_this_call": setup_s,
              "validation_s": val_s, "train_wall_s": wall - val_s,
              "validation_backend": config.validation_backend,
              "validation_compile_s_this_call": getattr(validator.scorer, "compile_s", None),
              "validation_wait_s_this_call": getattr(validator.scorer, "wait_s", None),
              "loop_time_s_this_call": loop_s,
              "env_steps_per_s": (ran * config.updates_per_chunk * config.batch_steps * n_seeds
                                  / loop_s) if loop_s else None,
              "best": validator.best, "policies": [str(seed_folder(out, seeds, s)) for s in seeds],
              "observation_names": list(config.observation_names)}
    if n_seeds > 1:
        atomic_write_json(out / "training.json", record)
    else:
        atomic_write_json(out / "run_summary.json", record)
    return record


def main_summary(record: dict[str, Any]) -> str:
    """The one-line JSON summary the CLI prints."""
    keys = ("backend", "seeds", "timesteps_per_seed", "wall_time_s", "train_wall_s",
            "validation_s", "env_steps_per_s", "best")
    return json.dumps({k: record[k] for k in keys})
