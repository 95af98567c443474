"""An interrupted search's state, kept after each generation, so that it can be resumed.

A :class:`SearchCheckpoint` is one file beside the search's output
(``.<OUT.toml>.search.npz`` for ``depth-design tune --write-config OUT.toml``),
rewritten whole (to a temporary name, then renamed) after every generation: the
search's key (:func:`search_key`: the configuration, the structure, the requirements,
the seed, ``maxiter``, ``popsize`` and the box), the round of a robust search and
its plants, the counts, and the solver's :class:`~.resumable.SearchState`. The state
is a few population-sized arrays: a write costs well under a millisecond against a
generation's seconds of margins and runs.

Examples
--------
>>> import tempfile, pathlib
>>> import numpy as np
>>> from depth_design.tuning.resumable import SearchState
>>> cp = SearchCheckpoint(pathlib.Path(tempfile.mkdtemp()) / "tuned.toml")
>>> cp.path.name
'.tuned.toml.search.npz'
>>> state = SearchState(2, {"population": np.zeros((4, 3))}, {"state": 1}, 12)
>>> cp.save({"seed": 0}, KeptSearch(1, np.zeros((1, 2)), [], 2, 40, 30, state))
>>> kept = cp.load({"seed": 0})
>>> kept.generations, kept.state.nfev, kept.state.arrays["population"].shape
(2, 12, (4, 3))
"""

from __future__ import annotations

import contextlib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config.config import Config
from ..config.toml import config_sha256
from ..core.errors import ConfigError
from ..core.files import write_bytes_atomic
from ..core.resume import check_same_key, json_from_array, npz_bytes
from .resumable import SearchState
from .settings import RobustRound

__all__ = ["KeptSearch", "SearchCheckpoint", "search_key"]


def search_key(config: Config, settings: dict[str, Any]) -> dict[str, Any]:
    """What makes two searches the same one: the configuration's TOML (by its SHA-256)
    and the search's ``settings`` (JSON values, by name)."""
    return {"config_sha256": config_sha256(config), **settings}


@dataclass(frozen=True)
class KeptSearch:
    """Where a search stands after a generation.

    Attributes
    ----------
    round : int
        The round of a robust search (1 without a box).
    plants : ndarray
        The box's plants the round's constraints hold on.
    rounds : list of RobustRound
        What the rounds before it found (``settings.robust.rounds``).
    generations : int
        Generations done over all rounds.
    n_candidates, n_simulated : int
        The search's counts so far.
    state : SearchState or None
        The round's solver after its last generation (None: the round has not begun).
    cache : dict of tuple to ndarray
        The constraint values of the round's candidates so far, by candidate (so that a
        resumed search evaluates, and counts, what the uninterrupted one does).
    """

    round: int
    plants: np.ndarray
    rounds: list[RobustRound]
    generations: int
    n_candidates: int
    n_simulated: int
    state: SearchState | None
    cache: dict[tuple[float, ...], np.ndarray] = field(default_factory=dict)


class SearchCheckpoint:
    """The kept state of the search whose design is written to ``out``."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self.path = self.out.parent / f".{self.out.name}.search.npz"

    def exists(self) -> bool:
        """Whether an interrupted search left its state here."""
        return self.path.is_file()

    def save(self, key: dict[str, Any], kept: KeptSearch) -> None:
        """Keep where the search stands (the file written whole, then renamed)."""
        arrays: dict[str, np.ndarray] = {"plants": kept.plants}
        if kept.cache:
            arrays["cache_keys"] = np.array(list(kept.cache), dtype=float)
            arrays["cache_rows"] = np.array(list(kept.cache.values()), dtype=float)
        meta: dict[str, Any] = {
            "key": key, "round": kept.round, "rounds": [r.to_dict() for r in kept.rounds],
            "generations": kept.generations, "n_candidates": kept.n_candidates,
            "n_simulated": kept.n_simulated, "state": None,
        }  # fmt: skip
        if kept.state is not None:
            names = list(kept.state.arrays)
            arrays.update({f"a{i}": kept.state.arrays[n] for i, n in enumerate(names)})
            meta["state"] = {"generation": kept.state.generation, "arrays": names,
                             "rng": kept.state.rng, "nfev": kept.state.nfev}  # fmt: skip
        write_bytes_atomic(self.path, npz_bytes(arrays, meta))

    def load(self, key: dict[str, Any]) -> KeptSearch:
        """Where the interrupted search of ``key`` stands.

        Raises
        ------
        ConfigError
            No kept search, a damaged file, or the search of another key (the message
            names the first field that differs, and both values).
        """
        if not self.exists():
            raise ConfigError(
                f"--resume: no interrupted search for {str(self.out)!r} (no {self.path.name} "
                "beside it); run it without --resume"
            )
        try:
            with np.load(self.path) as data:
                meta = json_from_array(data["meta"])
                plants = data["plants"]
                cache: dict[tuple[float, ...], np.ndarray] = {}
                if "cache_keys" in data.files:
                    rows = data["cache_rows"]
                    keys = (tuple(float(v) for v in k) for k in data["cache_keys"])
                    cache = {k: rows[i].copy() for i, k in enumerate(keys)}
                st = meta["state"]
                arrays = (
                    {} if st is None else {n: data[f"a{i}"] for i, n in enumerate(st["arrays"])}
                )
        except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
            raise ConfigError(
                f"--resume: the search state {self.path} cannot be read ({exc}); run the "
                "search again with --force"
            ) from None
        check_same_key(meta["key"], key, f"search for {str(self.out)!r}")
        state = None
        if st is not None:
            state = SearchState(int(st["generation"]), arrays, st["rng"], int(st["nfev"]))
        return KeptSearch(
            round=int(meta["round"]), plants=plants,
            rounds=[RobustRound.from_dict(r) for r in meta["rounds"]],
            generations=int(meta["generations"]), n_candidates=int(meta["n_candidates"]),
            n_simulated=int(meta["n_simulated"]), state=state, cache=cache,
        )  # fmt: skip

    def discard(self) -> None:
        """Remove the kept state (the search finished, or starts again), and what a kill
        while it was written left."""
        for stale in [self.path, *self.path.parent.glob(f".{self.path.name}.*.tmp")]:
            with contextlib.suppress(FileNotFoundError):
                stale.unlink()
