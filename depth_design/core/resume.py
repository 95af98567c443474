"""What the resumable commands keep beside their outputs, and check before resuming.

``montecarlo --out`` (:mod:`depth_design.campaigns.checkpoint`) and ``tune
--write-config`` (:mod:`depth_design.tuning.checkpoint`) keep the state of an
interrupted run with a key that says which run it is (the configuration's SHA-256,
the seed, the run's settings). :func:`check_same_key` refuses, in one line naming the
first field that differs and both values, to resume another run; :func:`npz_bytes`
writes the state's arrays and its JSON description as one ``.npz``, whose description
:func:`json_from_array` reads back (:func:`json_array` keeps it as an array).

Examples
--------
>>> check_same_key({"seed": 1, "n": 4}, {"seed": 1, "n": 4}, "campaign in 'out'")
>>> try:
...     check_same_key({"seed": 1}, {"seed": 2}, "campaign in 'out'")
... except ConfigError as exc:
...     print(str(exc).partition(" (allowed")[0])
--resume: the interrupted campaign in 'out' has seed 1, this one 2
>>> json_from_array(json_array({"a": [1, 2]}))
{'a': [1, 2]}
>>> with np.load(io.BytesIO(npz_bytes({"x": np.arange(3)}, {"n": 3}))) as kept:
...     kept["x"].tolist(), json_from_array(kept["meta"])
([0, 1, 2], {'n': 3})
"""

from __future__ import annotations

import io
import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from .errors import ConfigError

__all__ = ["check_same_key", "describe_key_value", "json_array", "json_from_array", "npz_bytes"]


def describe_key_value(field: str, value: Any) -> str:
    """A key's value as the refusal shows it (a SHA-256 shortened, a ``--vary`` list joined)."""
    if field == "config_sha256":
        return f"a configuration of SHA-256 {str(value)[:12]}…"
    if field == "vary":
        return repr(",".join(value)) if value else "no --vary"
    return repr(value)


def check_same_key(kept: Mapping[str, Any], key: Mapping[str, Any], what: str) -> None:
    """Refuse to resume ``what`` (``"campaign in 'out'"``) when the ``kept`` run's key
    is not ``key``.

    Raises
    ------
    ConfigError
        Naming the first field of ``key`` that differs, and both values.
    """
    for field, value in key.items():
        if kept.get(field) != value:
            raise ConfigError(
                f"--resume: the interrupted {what} has {field} "
                f"{describe_key_value(field, kept.get(field))}, this one "
                f"{describe_key_value(field, value)} (allowed: the same {field}, or run it "
                "again with --force and without --resume)"
            )


def json_array(doc: Any) -> np.ndarray:
    """A JSON document as a ``uint8`` array (a member of an ``.npz`` with no pickle)."""
    return np.frombuffer(json.dumps(doc).encode("utf-8"), dtype=np.uint8)


def json_from_array(array: np.ndarray) -> Any:
    """The document of :func:`json_array`."""
    return json.loads(bytes(array).decode("utf-8"))


def npz_bytes(arrays: Mapping[str, np.ndarray], meta: Any) -> bytes:
    """The bytes of an ``.npz`` (no pickle, uncompressed) of ``arrays`` and, as its member
    ``meta``, the JSON document ``meta`` (:func:`json_array`): a resumable run's state, to
    be written whole (:func:`~depth_design.core.files.write_bytes_atomic`)."""
    buf = io.BytesIO()
    np.savez(buf, allow_pickle=False, **arrays, meta=json_array(meta))
    return buf.getvalue()
