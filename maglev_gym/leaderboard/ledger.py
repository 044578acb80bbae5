"""The maintainer's ledger of accepted outside entries: what makes an entry "verified".

``maglev-bench verify --accept`` appends one JSON line per accepted entry to ``ledger.jsonl``
in the leaderboard output folder, beside ``entries/``: the entry's content hash
(``entries.content_hash``, of the canonical content of the stored file), its label, agent hash,
when, and the verification's coverage and private seeds. The leaderboard ranks an outside entry as
verified only if the ledger holds its content hash: a file copied into ``entries/`` with
``"verification": {"verified": true}``, or an accepted file edited afterwards, has no line and is
shown unverified. The file is append-only: each append rewrites it atomically (the old lines
unchanged, the new line after them) under an exclusive lock, so a reader never sees half a line.
"""

from __future__ import annotations

import fcntl
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from maglev_gym.common import files
from maglev_gym.common.errors import UserInputError

LEDGER_FILE = "ledger.jsonl"
"""The ledger's name inside a leaderboard output folder."""
MAX_LEDGER_BYTES = 64 * 2**20
"""The largest ledger read (64 MiB, some 200 000 lines)."""


class LedgerError(UserInputError):
    """A ledger line that is not a JSON object with a ``content_hash``."""


def ledger_path(out_dir: str | Path) -> Path:
    """The ledger of a leaderboard output folder."""
    return Path(out_dir) / LEDGER_FILE


def read_lines(out_dir: str | Path) -> list[dict[str, Any]]:
    """The ledger's lines (empty if there is none); ``LedgerError`` naming the first bad line."""
    path = ledger_path(out_dir)
    if not path.exists():
        return []
    text = files.read_text_limited(path, MAX_LEDGER_BYTES, "ledger", out_dir)
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = files.parse_json(line, f"{path} line {n}")
        except files.UnsafeFileError as exc:
            raise LedgerError(str(exc)) from None
        if not isinstance(record, dict) or not isinstance(record.get("content_hash"), str):
            raise LedgerError(f"{path} line {n}: expected a JSON object with a 'content_hash'")
        out.append(record)
    return out


def accepted_hashes(out_dir: str | Path) -> frozenset[str]:
    """The content hashes the ledger holds."""
    return frozenset(r["content_hash"] for r in read_lines(out_dir))


def append(out_dir: str | Path, record: Mapping[str, Any]) -> Path:
    """Append ``record`` (holding ``content_hash``) as one line, atomically, under a lock."""
    if not isinstance(record.get("content_hash"), str):
        raise ValueError("a ledger record needs its entry's 'content_hash'")
    path = ledger_path(out_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    line = json.dumps(files.json_safe(dict(record)), sort_keys=True, separators=(",", ":"))
    with open(path.parent / f".{LEDGER_FILE}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        old = files.read_limited(path, MAX_LEDGER_BYTES, "ledger", out_dir) if path.exists() else b""
        if old and not old.endswith(b"\n"):
            old += b"\n"
        files.atomic_write_bytes(path, old + line.encode() + b"\n")
    return path
