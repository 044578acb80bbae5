"""Output files: atomic writes and the run record (command, resolved config, versions, hardware)."""

from __future__ import annotations

import json
import math
import os
import platform
import shutil
import sys
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

_UMASK = os.umask(0)
os.umask(_UMASK)

RUN_RECORD = "run.json"
"""The run record every output folder gets (``write_run_record``)."""
PACKAGES = ("maglev-gym", "gymnasium", "numpy", "scipy", "qpsolvers", "proxsuite", "daqp",
            "quadprog", "stable-baselines3", "torch")


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temporary file and rename: never a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give results normal permissions
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) atomically, like ``atomic_write_bytes``."""
    return atomic_write_bytes(path, text.encode())


def atomic_write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON atomically (arrays, dataclasses and paths converted)."""
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_jsonable)
                             + "\n")


def _jsonable(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if hasattr(obj, "__dataclass_fields__"):
        import dataclasses
        return dataclasses.asdict(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def versions() -> dict[str, str]:
    """Python and the installed versions of the packages the results depend on."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def hardware() -> dict[str, Any]:
    """CPU model, core count, machine and operating system of this computer."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "machine": platform.machine(),
            "system": platform.system()}


def write_run_record(out_dir: str | Path, config: Any, argv: list[str] | None = None) -> Path:
    """Write ``run.json`` (command line, resolved config, versions, hardware) into ``out_dir``."""
    record = {"command": list(sys.argv if argv is None else argv), "config": config,
              "versions": versions(), "hardware": hardware()}
    return atomic_write_json(Path(out_dir) / RUN_RECORD, record)


def json_safe(obj: Any) -> Any:
    """Replace NaN and infinities with None (strict JSON), recursively; round floats to 9
    significant digits for readable, stable files."""
    if isinstance(obj, float):
        return None if not math.isfinite(obj) else float(f"{obj:.9g}")
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and getattr(obj, "ndim", 1) == 0:
        return json_safe(obj.item())
    if hasattr(obj, "tolist"):
        return json_safe(obj.tolist())
    return obj


def write_outputs(out_dir: str | Path, files: dict[str, Any], config: Any,
                  owned: tuple[str, ...] = (), argv: list[str] | None = None) -> list[Path]:
    """Write ``files`` (name -> JSON object, str or bytes) and ``run.json`` into ``out_dir``
    as one set.

    Everything is first written into a temporary sibling folder, so a failure midway leaves
    the previous outputs as they were. Then ``run.json`` and the ``owned`` files (every name
    the command can write) that this run does not write are removed, and the new files are
    renamed in, ``run.json`` last: a folder without ``run.json`` is an unfinished one. Files the
    command does not own are kept. ``argv`` is the command line recorded (default: sys.argv).
    """
    out = Path(out_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp"))
    try:
        for name, content in files.items():
            if isinstance(content, bytes):
                atomic_write_bytes(staging / name, content)
            elif isinstance(content, str):
                atomic_write_text(staging / name, content)
            else:
                atomic_write_json(staging / name, json_safe(content))
        write_run_record(staging, json_safe(config), argv)
        out.mkdir(exist_ok=True)
        for name in (RUN_RECORD, *(n for n in owned if n not in files)):
            (out / name).unlink(missing_ok=True)
        for name in (*files, RUN_RECORD):
            os.replace(staging / name, out / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return [out / name for name in (*files, RUN_RECORD)]
