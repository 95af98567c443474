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
write is then the size of a chunk, not of the campaign so far. The files are also
the campaign's table of runs (:mod:`.runs`): a :class:`StoredChunk` reads one
array of a file when it is asked for, so a campaign with a checkpoint holds one
chunk, or one column, in memory at a time, however many runs it has.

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
...                    filter_settled_step=1, seeds=np.array([7, 8]), samples={},
...                    stable=np.array([True, False]), margins={})
>>> kept = cp.save(part)
>>> kept.size, kept.array("metric:a").tolist()
(2, [1.0, 2.0])
>>> sorted(cp.start(key, resume=True))
[2]
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import struct
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..config.config import Config
from ..config.toml import config_sha256
from ..core.errors import ConfigError
from ..core.files import write_bytes_atomic, write_text_atomic
from ..core.resume import check_same_key, json_from_array, npz_bytes
from .chunks import ChunkResult

__all__ = ["FORMAT", "Checkpoint", "StoredChunk", "campaign_key", "checkpoint_dir"]

_KEY_FILE = "campaign.json"

#: The layout of the chunk files (in the campaign key: a checkpoint of another layout is
#: not resumed). 3: each chunk keeps its runs' ``diverged`` column.
FORMAT = 3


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
    return {
        "checkpoint_format": FORMAT,
        "config_sha256": config_sha256(config),
        "seed": config.sensor.seed,
        "vary": list(vary),
        "n": n,
        "chunk_size": chunk_size,
        "engine": engine,
    }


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

    def start(self, key: dict[str, Any], resume: bool) -> dict[int, StoredChunk]:
        """Open the checkpoint for the campaign ``key``; the finished chunks, by start
        (their files' descriptions: the arrays stay on disk).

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
        check_same_key(old, key, f"campaign in {str(self.out)!r}")
        for stale in self.path.glob(".*.tmp"):  # a write cut short by a kill
            stale.unlink()
        kept = map(StoredChunk.open, sorted(self.path.glob("chunk-*.npz")))
        return {part.start: part for part in kept}

    def save(self, part: ChunkResult) -> StoredChunk:
        """Keep one finished chunk (written whole, then renamed into place); its file."""
        values = part.arrays()
        names = list(values)
        # members by position: a metric's dotted name is not a file name
        arrays = {f"a{i}": values[name] for i, name in enumerate(names)}
        meta = {
            "start": part.start,
            "size": part.size,
            "arrays": names,
            "nees_available": part.nees_available,
            "filter_settled_step": part.filter_settled_step,
        }
        data = npz_bytes(arrays, meta)
        path = self.path / f"chunk-{part.start:012d}.npz"
        write_bytes_atomic(path, data)
        # described from the bytes written, not read back
        return StoredChunk.read(path, io.BytesIO(data))

    def discard(self) -> None:
        """Remove the checkpoint (the campaign finished, or starts again)."""
        with contextlib.suppress(FileNotFoundError):
            shutil.rmtree(self.path)

    def finished(self) -> int:
        """How many chunks are kept."""
        return len(list(self.path.glob("chunk-*.npz"))) if self.path.is_dir() else 0


class StoredChunk:
    """A finished chunk's file: its description at hand, each array read when asked for.

    It answers as a :class:`~depth_design.campaigns.chunks.ChunkResult` does
    (``start``, ``size``, ``names``, ``array(name)``, ``nees_available``,
    ``filter_settled_step``), for the table of runs (:mod:`.runs`).
    """

    def __init__(self, path: Path, meta: dict[str, Any], offsets: np.ndarray) -> None:
        self.path = path
        self.start = int(meta["start"])
        self.size = int(meta["size"])
        self.names = [str(n) for n in meta["arrays"]]
        self.nees_available = bool(meta["nees_available"])
        self.filter_settled_step = int(meta["filter_settled_step"])
        self._index = {name: i for i, name in enumerate(self.names)}
        self._offsets = offsets

    @classmethod
    def open(cls, path: Path) -> StoredChunk:
        """Read a chunk file's description and where each array starts in it (a damaged
        file is a :class:`ConfigError`)."""
        with _reading(path), open(path, "rb") as fh:
            return cls.read(path, fh)

    @classmethod
    def read(cls, path: Path, fh: Any) -> StoredChunk:
        """The description of the chunk file ``path`` whose bytes ``fh`` reads."""
        with zipfile.ZipFile(fh) as zf:
            meta = json_from_array(_read_member(fh, _data_offset(zf, fh, "meta.npy")))
            names = meta["arrays"]
            offsets = np.array([_data_offset(zf, fh, f"a{i}.npy") for i in range(len(names))])
        return cls(path, meta, offsets)

    def array(self, name: str) -> np.ndarray:
        """One array of the chunk, read from its file."""
        offset = int(self._offsets[self._index[name]])
        with _reading(self.path), open(self.path, "rb") as fh:
            return _read_member(fh, offset)

    def __repr__(self) -> str:
        return f"StoredChunk({str(self.path)!r}, start={self.start}, size={self.size})"


def _data_offset(zf: zipfile.ZipFile, fh: Any, member: str) -> int:
    """Where a stored (uncompressed, as ``np.savez`` writes) member's bytes start.

    ``np.load`` of an ``.npz`` parses the whole zip directory at each call (about 1 ms
    for a chunk's 80 arrays); a column of a campaign is one array of every chunk, so the
    offsets are found once, here, from the member's local header (zip format: 30 bytes,
    then the name and the extra field, whose lengths end the header).
    """
    info = zf.getinfo(member)
    if info.compress_type != zipfile.ZIP_STORED:
        raise ValueError(f"{member} is compressed")
    fh.seek(info.header_offset)
    header = fh.read(30)
    if len(header) != 30 or header[:4] != b"PK\x03\x04":
        raise ValueError(f"no local header for {member}")
    name_len, extra_len = struct.unpack("<HH", header[26:30])
    return info.header_offset + 30 + name_len + extra_len


def _read_member(fh: Any, offset: int) -> np.ndarray:
    fh.seek(offset)
    return np.lib.format.read_array(fh, allow_pickle=False)


@contextlib.contextmanager
def _reading(path: Path) -> Iterator[None]:
    try:
        yield
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        if not path.exists():
            raise ConfigError(
                f"the campaign's table of runs was kept in {path.parent}, which is gone "
                "(the checkpoint was discarded)"
            ) from None
        raise ConfigError(
            f"--resume: the checkpoint file {path} cannot be read ({exc}); run the campaign "
            "again with --force"
        ) from None
