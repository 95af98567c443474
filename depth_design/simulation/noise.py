"""The noise of a batch's runs, drawn block by block in the order the reference draws it.

A run's noise is that of :func:`~depth_design.model.sensors.draw_noise` for its
seed: ``default_rng(seed)`` gives the ``(n, 3)`` measurement normals, then the
``(n, 4)`` process normals. :class:`BatchNoise` draws them block by block from
one generator per run (so that memory does not grow with the run's length),
skipping each process generator past the run's measurement normals first.
Process noise with all-zero standard deviations is not drawn at all (adding
``0·w`` leaves the state as it is, and nothing is drawn after it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.errors import ConfigError
from .spec import BatchSpec

__all__ = ["BatchNoise", "check_batch_noise"]


class BatchNoise:
    """The noise of each run, block by block, in the order the reference draws it."""

    def __init__(
        self,
        spec: BatchSpec,
        n: int,
        noise: np.ndarray | None,
        process_noise: np.ndarray | None,
    ) -> None:
        B = len(spec)
        self.B, self.n = B, n
        self.v_std = np.ascontiguousarray(spec.noise_std.T, dtype=float)  # (3, B)
        self.w_std = np.ascontiguousarray(spec.process_noise_std.T, dtype=float)  # (4, B)
        self.has_w = process_noise is not None or bool(np.any(self.w_std > 0))
        self.given_v = None if noise is None else check_batch_noise(noise, B, n, 3, "noise")
        self.given_w = (
            None
            if process_noise is None
            else check_batch_noise(process_noise, B, n, 4, "process_noise")
        )
        # what the normals are multiplied by: given noise is used as it is
        self.v_scale = self.v_std if noise is None else np.ones((3, B))
        self.w_scale = self.w_std if process_noise is None else np.ones((4, B))
        self.gen_v: list[np.random.Generator] = []
        self.gen_w: list[np.random.Generator] = []
        if self.given_v is None:
            self.gen_v = [np.random.default_rng(int(s)) for s in spec.seeds]
        if self.has_w and self.given_w is None:
            # the process normals follow the run's n×3 measurement normals
            self.gen_w = [np.random.default_rng(int(s)) for s in spec.seeds]
            for g in self.gen_w:
                left = 3 * n
                while left:
                    take = min(left, 2**20)
                    g.standard_normal(take)
                    left -= take

    def block(self, k0: int, k1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Steps ``k0 … k1−1``: the measurement normals ``(B, T, 3)`` and their scale
        ``(3, B)``, the process normals ``(B, T, 4)`` (``(B, 0, 4)`` without process noise)
        and theirs ``(4, B)``; runs first, as each run's generator fills them. The noise of
        step ``j`` of run ``b`` is ``normals[b, j] · scale[:, b]`` (given noise: scale 1)."""
        V = self._normals(self.given_v, self.gen_v, k0, k1, 3)
        W = (
            self._normals(self.given_w, self.gen_w, k0, k1, 4)
            if self.has_w
            else np.empty((self.B, 0, 4))
        )
        return V, self.v_scale, W, self.w_scale

    def _normals(
        self, given: np.ndarray | None, gens: list[np.random.Generator], k0: int, k1: int, m: int
    ) -> np.ndarray:
        """Steps ``k0 … k1−1`` of ``m`` normals ``(B, k1 − k0, m)``: the given ones, or
        each run's generator's next ones."""
        if given is not None:
            return np.ascontiguousarray(given[:, k0:k1, :])
        out = np.empty((self.B, k1 - k0, m))
        for b, g in enumerate(gens):
            g.standard_normal(out=out[b])
        return out


def check_batch_noise(arr: Any, B: int, n: int, width: int, name: str) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if a.shape != (B, n, width):
        raise ConfigError(f"{name} must be an array of shape ({B}, {n}, {width}); got {a.shape}")
    if name == "process_noise" and not np.all(np.isfinite(a)):
        # measurement noise may be non-finite (a missing reading); the plant's may not
        raise ConfigError("process_noise must be finite; got a non-finite value")
    return a
