"""The engines a campaign runs its chunks on.

``"batch"`` is :func:`depth_design.simulation.batch.simulate_batch`, the runs of a
chunk side by side; ``"reference"`` is :func:`depth_design.simulation.loop.simulate`
run by run (slow; the check of the first). :mod:`.chunks` runs a chunk on either.

Examples
--------
>>> ENGINES
('batch', 'reference')
"""

from __future__ import annotations

__all__ = ["ENGINES"]

#: The engines a campaign can run on.
ENGINES = ("batch", "reference")
