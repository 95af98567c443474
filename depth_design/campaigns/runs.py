"""A campaign's table of runs: every run's seed, samples, metrics and loop checks, chunk by chunk.

A :class:`RunTable` is the campaign's finished chunks in order, each a
:class:`~depth_design.campaigns.chunks.ChunkResult` in memory or a
:class:`~depth_design.campaigns.checkpoint.StoredChunk` on disk (the checkpoint's
file, read an array at a time). It gives one column of the whole campaign at a
time (:meth:`RunTable.column`) and the rows a chunk at a time
(:meth:`RunTable.blocks`), so that the statistics, the figures and ``runs.csv`` of a
campaign kept on disk need one column, or one chunk, in memory, whatever the
number of runs. :class:`Columns` is a read-only mapping over one group of columns
(``per_run``: the metrics; ``samples``), each read when it is looked up.

The columns are named by group: ``"metric:<name>"``, ``"sample:<name>"``,
``"margin:<name>"``, and ``"seeds"``, ``"stable"``, ``"tail_max_error"``.

Examples
--------
>>> import numpy as np
>>> from depth_design.campaigns.chunks import ChunkResult
>>> def part(start, rmse):
...     m = len(rmse)
...     return ChunkResult(start=start, metrics={"rmse": np.array(rmse)},
...                        nees_step_sum=np.zeros(2), nis_step_sum=np.zeros(2),
...                        nees_available=True, tail_max_error=np.zeros(m),
...                        depth_samples=np.zeros((m, 1)), filter_settled_step=0,
...                        seeds=np.arange(start, start + m), samples={},
...                        stable=np.ones(m, bool), margins={})
>>> table = RunTable([part(2, [0.3]), part(0, [0.1, 0.2])])
>>> table.n, table.column("metric:rmse").tolist()
(3, [0.1, 0.2, 0.3])
>>> dict(table.group("metric"))["rmse"].tolist()
[0.1, 0.2, 0.3]
>>> table.group("metric")
<1 columns of 3 runs: rmse>
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Protocol

import numpy as np

from ..core.errors import ConfigError

__all__ = ["ChunkPart", "Columns", "RunTable"]


class ChunkPart(Protocol):
    """A finished chunk as the table reads it (a ChunkResult or a StoredChunk)."""

    @property
    def start(self) -> int: ...
    @property
    def size(self) -> int: ...
    @property
    def names(self) -> list[str]: ...
    @property
    def nees_available(self) -> bool: ...
    @property
    def filter_settled_step(self) -> int: ...
    def array(self, name: str) -> np.ndarray: ...


class RunTable:
    """The finished chunks of a campaign, in order of their first run.

    Parameters
    ----------
    parts : sequence of ChunkPart
        The chunks, in any order; together they must be runs ``0 … n−1``.

    Raises
    ------
    ConfigError
        When the chunks leave a gap or overlap.
    """

    def __init__(self, parts: Sequence[ChunkPart]) -> None:
        self.parts = sorted(parts, key=lambda p: p.start)
        n = 0
        for p in self.parts:
            if p.start != n:
                raise ConfigError(
                    f"the campaign's chunks do not follow each other: a chunk starts at run "
                    f"{p.start}, after {n} runs"
                )
            n += p.size
        self.n = n
        self.names: list[str] = list(self.parts[0].names) if self.parts else []

    def column(self, name: str) -> np.ndarray:
        """One column of every run, read chunk by chunk."""
        if name not in self.names:
            raise KeyError(name)
        return np.concatenate([p.array(name) for p in self.parts])

    def group(self, group: str) -> Columns:
        """The columns ``"<group>:<name>"`` as a mapping ``name → column``."""
        return Columns(self, group)

    def blocks(
        self, names: Sequence[str], rows: int = 10_000
    ) -> Iterator[tuple[int, list[np.ndarray]]]:
        """``(first run, columns)`` of at most ``rows`` runs at a time, a chunk's arrays
        read once each."""
        for p in self.parts:
            arrays = [p.array(name) for name in names]
            for lo in range(0, p.size, rows):
                yield p.start + lo, [a[lo : lo + rows] for a in arrays]


class Columns(Mapping[str, np.ndarray]):
    """A read-only mapping over one group of a :class:`RunTable`'s columns, each
    read (chunk by chunk) when it is looked up; ``dict(columns)`` reads them all."""

    def __init__(self, table: RunTable, group: str) -> None:
        self._table = table
        self._prefix = f"{group}:"
        self._keys = [k[len(self._prefix) :] for k in table.names if k.startswith(self._prefix)]

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._keys:
            raise KeyError(key)
        return self._table.column(self._prefix + key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)

    def __contains__(self, key: object) -> bool:
        return key in self._keys

    def __repr__(self) -> str:
        more = "…" if len(self._keys) > 4 else ""
        return f"<{len(self)} columns of {self._table.n} runs: {', '.join(self._keys[:4])}{more}>"
