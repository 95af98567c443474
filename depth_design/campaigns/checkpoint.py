"""A campaign's finished chunks, kept on disk as it runs, so that it can be resumed.

A :class:`Checkpoint` is a folder beside the campaign's output folder
(``.<out>.checkpoint``): ``campaign.json`` says which campaign it is (the
:func:`campaign_key`: the configuration, the sampled box, ``n``, the seed, the
chunk size and the engine), and each finished chunk's
:class:`~depth_design.campaigns.chunks.ChunkResult` is one ``chunk-<start>.npz``,
written whole (to a temporary name, then renamed) as soon as the chunk is back.
A chunk's result is a pure function of the campaign and the chunk
(:func:`~depth_design.campaigns.chunks.run_chunk`), and the merge takes the chunks
in order, so a campaign resumed from its finished chunks gives the same numbers,
bit for bit, as one that was never interrupted. A run killed while writing leaves
at most a temporary file, which the next run removes.

One file per chunk rather than one merged file rewritten as chunks finish: each
write is then the size of a chunk, not of the campaign so far.

Examples
--------
>>> import tempfile, pathlib
>>> import numpy as np
>>> from depth_design.campaigns.chunks import ChunkResult
>>> cp = Checkpoint(pathlib.Path(tempfile.mkdtemp()) / "run")
>>> key = {"n": 4, "seed": 0}
>>> cp.start(key, resume=False)
{}
>>> part = ChunkResult(start=2, metrics={"a": np.array([1.0, 2.0])}, nees_step_sum=np.zeros(3),
...                    nis_step_sum=np.zeros(3), nees_available=True,
...                    tail_max_error=np.zeros(2), depth_samples=np.zeros((2, 1)),
...                    filter_settled_step=1)
>>> cp.save(part)
>>> sorted(cp.start(key, resume=True))
[2]
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import shutil
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..config.config import Config
from ..config.toml import config_to_toml
from ..core.errors import ConfigError
from ..core.files import write_bytes_atomic, write_text_atomic
from .chunks import ChunkResult

__all__ = ["Checkpoint", "campaign_key", "checkpoint_dir"]

_KEY_FILE = "campaign.json"
_FIELDS = ("nees_step_sum", "nis_step_sum", "tail_max_error", "depth_samples")


def checkpoint_dir(out: Path) -> Path:
    """Where the checkpoint of a campaign written to ``out`` lives: ``.<out>.checkpoint``
    beside it (the staging area's folder)."""
    out = Path(out)
    return out.parent / f".{out.name}.checkpoint"


def campaign_key(
    config: Config, vary: list[str], n: int, chunk_size: int, engine: str
) -> dict[str, Any]:
    """What makes two campaigns the same one: their results are then the same.

    The configuration enters by the SHA-256 of its TOML text (every key, the seed
    included); the scheduler does not enter (a chunk's result does not depend on where
    it ran).
    """
    text = config_to_toml(config)
    return {
        "config_sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(),
        "seed": config.sensor.seed,
        "vary": list(vary),
        "n": n,
        "chunk_size": chunk_size,
        "engine": engine,
    }


def _describe(field: str, value: Any) -> str:
    if field == "config_sha256":
        return f"a configuration of SHA-256 {str(value)[:12]}…"
    if field == "vary":
        return repr(",".join(value)) if value else "no --vary"
    return repr(value)


class Checkpoint:
    """The finished chunks of the campaign written to ``out``.

    Parameters
    ----------
    out : path
        The campaign's output folder (the checkpoint is :func:`checkpoint_dir` of it).
    """

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self.path = checkpoint_dir(self.out)

    def exists(self) -> bool:
        """Whether an interrupted campaign left its checkpoint here."""
        return (self.path / _KEY_FILE).is_file()

    def start(self, key: dict[str, Any], resume: bool) -> dict[int, ChunkResult]:
        """Open the checkpoint for the campaign ``key``; the finished chunks, by start.

        Without ``resume`` a new checkpoint is begun (an old one is removed: the
        caller has checked that it may be); with it, the campaign must be the same.

        Raises
        ------
        ConfigError
            ``resume`` without a checkpoint, or with one of another campaign (the
            message names the first field that differs, and both values).
        """
        if not resume:
            self.discard()
            self.path.mkdir(parents=True)
            write_text_atomic(self.path / _KEY_FILE, json.dumps(key, indent=2) + "\n")
            return {}
        if not self.exists():
            raise ConfigError(
                f"--resume: no interrupted campaign for --out {str(self.out)!r} (no "
                f"{self.path.name}/{_KEY_FILE} beside it); run it without --resume"
            )
        try:
            old = json.loads((self.path / _KEY_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"--resume: cannot read {self.path / _KEY_FILE}: {exc}") from None
        for field, value in key.items():
            if old.get(field) != value:
                raise ConfigError(
                    f"--resume: the interrupted campaign in {str(self.out)!r} has "
                    f"{field} {_describe(field, old.get(field))}, this one "
                    f"{_describe(field, value)} (allowed: the same {field}, or run it again "
                    "with --force and without --resume)"
                )
        for stale in self.path.glob(".*.tmp"):  # a write cut short by a kill
            stale.unlink()
        return {part.start: part for part in map(_load, sorted(self.path.glob("chunk-*.npz")))}

    def save(self, part: ChunkResult) -> None:
        """Keep one finished chunk (written whole, then renamed into place)."""
        arrays: dict[str, np.ndarray] = {f: getattr(part, f) for f in _FIELDS}
        names = list(part.metrics)
        for i, name in enumerate(names):
            arrays[f"metric_{i}"] = part.metrics[name]
        meta = {
            "start": part.start,
            "metrics": names,
            "nees_available": part.nees_available,
            "filter_settled_step": part.filter_settled_step,
        }
        arrays["meta"] = np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)
        buf = io.BytesIO()
        np.savez(buf, allow_pickle=False, **arrays)
        write_bytes_atomic(self.path / f"chunk-{part.start:012d}.npz", buf.getvalue())

    def discard(self) -> None:
        """Remove the checkpoint (the campaign finished, or starts again)."""
        with contextlib.suppress(FileNotFoundError):
            shutil.rmtree(self.path)

    def finished(self) -> int:
        """How many chunks are kept."""
        return len(list(self.path.glob("chunk-*.npz"))) if self.path.is_dir() else 0


def _load(path: Path) -> ChunkResult:
    try:
        with np.load(path) as data:
            meta = json.loads(bytes(data["meta"]).decode("utf-8"))
            metrics = {name: data[f"metric_{i}"] for i, name in enumerate(meta["metrics"])}
            fields = {f: data[f] for f in _FIELDS}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise ConfigError(
            f"--resume: the checkpoint file {path} cannot be read ({exc}); run the campaign "
            "again with --force"
        ) from None
    return ChunkResult(
        start=int(meta["start"]), metrics=metrics, nees_available=bool(meta["nees_available"]),
        filter_settled_step=int(meta["filter_settled_step"]), **fields,
    )  # fmt: skip
