"""A campaign's runs, chunk by chunk: their seeds, sampled parameters, plants and gains.

:class:`CampaignPlan` makes the :class:`~depth_design.campaigns.chunks.ChunkTask` of
any chunk from the campaign's description alone (:func:`~.sampling.run_seeds` and
:func:`~.sampling.sample_parameters` give a chunk's values without the others'), so
that a campaign holds the inputs of the chunk it runs, not those of all its runs.

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.system import build_models
>>> from depth_design.campaigns.sampling import parse_vary
>>> plan = CampaignPlan(build_models(Config()), 10, parse_vary("a2=±20%"), "batch", 4)
>>> list(plan.starts), plan.task(8).seeds.size, plan.task(8).plant.shape
([0, 4, 8], 2, (2, 5))
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from ..model.stacked import VEHICLE_FIELDS, vehicle_params
from ..system.models import LoopModels
from .chunks import ChunkTask
from .sampling import VaryItem, run_seeds, sample_parameters, truth_rows

__all__ = ["FAN_POINTS", "GAIN_FIELDS", "CampaignPlan"]

#: Steps of the depth samples kept for the fan of responses (at most).
FAN_POINTS = 400

#: The gains a run carries, in the order of ``ChunkTask.gains``'s columns.
GAIN_FIELDS = ("kp", "ki", "kd", "u_limit_deg")


@dataclass(frozen=True)
class CampaignPlan:
    """The ``n`` runs of a campaign of ``models``, in chunks of ``chunk_size``.

    Parameters
    ----------
    models : LoopModels
        The nominal design (its ``sensor.seed`` seeds the campaign).
    n : int
    items : tuple of VaryItem
        The sampled parameters.
    engine : str
    chunk_size : int
    """

    models: LoopModels
    n: int
    items: tuple[VaryItem, ...]
    engine: str
    chunk_size: int

    @property
    def starts(self) -> range:
        """The first run of each chunk."""
        return range(0, self.n, self.chunk_size)

    @property
    def sample_every(self) -> int:
        """Steps between the depth samples of the fan of responses."""
        return max(1, math.ceil(self.models.config.n_steps / FAN_POINTS))

    def task(self, start: int) -> ChunkTask:
        """The chunk whose first run is ``start``."""
        config = self.models.config
        stop = min(start + self.chunk_size, self.n)
        m = stop - start
        samples = sample_parameters(config, self.n, self.items, start, stop)
        plant = np.tile(vehicle_params(config.vehicle), (m, 1))
        for j, name in enumerate(VEHICLE_FIELDS):
            if name in samples:
                plant[:, j] = samples[name]
        c = config.controller
        gains = np.tile([c.kp, c.ki, c.kd, c.u_limit_deg], (m, 1))
        for j, name in enumerate(GAIN_FIELDS):
            if name in samples:
                gains[:, j] = samples[name]
        return ChunkTask(
            config=config,
            models=self.models,
            engine=self.engine,
            start=start,
            seeds=run_seeds(config.sensor.seed, self.n, start, stop),
            plant=plant,
            gains=gains,
            sample_every=self.sample_every,
            truth=truth_rows(config, samples, m),
            samples=samples,
        )

    def tasks(self, starts: Iterable[int] | None = None) -> Iterator[ChunkTask]:
        """The chunks (all, or those starting at ``starts``), made one at a time."""
        for start in self.starts if starts is None else starts:
            yield self.task(start)
