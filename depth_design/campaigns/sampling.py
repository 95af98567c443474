"""What a campaign samples: parameters within ± widths (``--vary``), and the runs' seeds.

Reproducibility. From ``SeedSequence(config.sensor.seed)`` two children are
spawned: the first spawns one child per run, whose first 64-bit word (shifted
to 63 bits) is the run's ``sensor.seed`` (:func:`run_seeds`), so run ``i`` is
exactly ``simulate(config with sensor.seed = seeds[i])``; the second seeds the
generator of the parameter samples (:func:`sample_parameters`), which draws
``(n, 9)`` uniforms on ``[−1, 1]`` for all the parameters of :data:`VARY_FIELDS`
in that order and uses the columns of the varied ones (so varying one more
parameter does not change the others' samples).

Sampling. ``"u0=±10%,a2=±20%"`` samples each named parameter uniformly within
± that fraction of its nominal value (``"kd=±0.05"`` without ``%``: within ±
that amount, in the parameter's unit). Vehicle parameters are those of the
TRUE plant: the controller and the filter keep the nominal design (a robustness
study of the design as built). When the truth is a nonlinear vehicle
(``[plant] model``, :mod:`depth_design.model.truth`), its coefficients are what
varies (``"M_uw=±20%"``, the keys of its section, e.g. ``[remus100]``) instead
of ``[vehicle]``'s, which is then the design model only; their uniforms are
drawn after the first nine, ``(n, k)`` for the section's k numeric keys. Every
sampled value must satisfy the field's constraint at both ends of its range
(:func:`parse_vary`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..config.config import SECTIONS, Config
from ..control.registry import STRUCTURES
from ..control.settings import Controller
from ..core.errors import ConfigError
from ..core.ranges import RangeItem, range_items
from ..model.stacked import VEHICLE_FIELDS
from ..model.truth import TRUTH_MODELS
from ..model.vehicle import Vehicle

__all__ = [
    "VARY_FIELDS",
    "VaryItem",
    "parse_vary",
    "run_seeds",
    "sample_parameters",
    "truth_fields",
    "truth_rows",
]

#: Parameters ``vary`` can sample, in the order their uniforms are drawn.
VARY_FIELDS = (*VEHICLE_FIELDS, "kp", "ki", "kd", "u_limit_deg")

#: Confidence level of the interval on each metric's mean.
CI_LEVEL = 0.95

#: Steps of the depth samples kept for the fan of responses (at most).
FAN_POINTS = 400


# ---------------------------------------------------------------------------
# parameter sampling


#: One sampled parameter: uniform within ``± half_width`` (× nominal if relative).
VaryItem = RangeItem


def _allowed(config: Config | None) -> tuple[str, ...]:
    """The parameters ``--vary`` may name: the linear truth's and the gains, or, with a
    nonlinear truth, its coefficients and the gains."""
    gains = VARY_FIELDS[len(VEHICLE_FIELDS) :]
    if config is None:
        return VARY_FIELDS + tuple(
            f for model in TRUTH_MODELS for f in truth_fields(model) if f not in VARY_FIELDS
        )
    if config.plant.linear:
        return VARY_FIELDS
    return (*truth_fields(config.plant.model), *gains)


def truth_fields(model: str) -> tuple[str, ...]:
    """The varied coefficients of the nonlinear truth plant ``model`` (its section's float
    keys), or none for the linear plant.

    Examples
    --------
    >>> truth_fields("linear"), "M_uwl" in truth_fields("remus100")
    ((), True)
    """
    truth = TRUTH_MODELS[model]
    if truth.linear:
        return ()
    cls = SECTIONS[truth.sections[0]]
    return tuple(f.name for f in dataclasses.fields(cls) if f.type in ("float", float))


def _truth_section(config: Config | None) -> Any:
    if config is None or config.plant.linear:
        return None
    return getattr(config, TRUTH_MODELS[config.plant.model].sections[0])


def _field_constraint(name: str, config: Config | None) -> Any:
    section = _truth_section(config)
    if section is not None and name in truth_fields(config.plant.model):  # type: ignore[union-attr]
        cls: type = type(section)
    else:
        cls = Vehicle if name in VEHICLE_FIELDS else Controller
    return next(f for f in dataclasses.fields(cls) if f.name == name).metadata["constraint"]


def parse_vary(spec: str | None, config: Config | None = None) -> tuple[VaryItem, ...]:
    """Parse ``"u0=±10%,a2=±20%,kd=±0.05"`` into items (``+-`` may stand for ``±``).

    Parameters
    ----------
    spec : str or None
        Comma-separated ``name=±X%`` (relative) or ``name=±X`` (absolute) items;
        ``None`` or ``""`` samples nothing.
    config : Config, optional
        When given, each parameter's range around its nominal value is checked
        against the field's constraint (e.g. ``tau_act`` must stay > 0).

    Raises
    ------
    ConfigError
        Naming the item, on an unknown parameter, a malformed item, a
        duplicate, a zero width, or a range the parameter does not allow.

    Examples
    --------
    >>> [i.describe() for i in parse_vary("u0=±10%, a2=+-20%,kd=±0.05")]
    ['u0=±10%', 'a2=±20%', 'kd=±0.05']
    >>> parse_vary("a3=±10%")
    Traceback (most recent call last):
    ...
    depth_design.core.errors.ConfigError: --vary item 'a3=±10%' names an unknown parameter ...
    """
    items: list[VaryItem] = []
    allowed = _allowed(config)
    for item in range_items(spec, "--vary"):
        name, raw = item.name, item.text
        if name not in allowed:
            hint = ""
            if config is not None and not config.plant.linear and name in VEHICLE_FIELDS:
                hint = (
                    f" ([vehicle] is the design model; the truth flown is plant.model = "
                    f"{config.plant.model!r}, whose coefficients vary)"
                )
            raise ConfigError(
                f"--vary item {raw!r} names an unknown parameter {name!r}{hint}; "
                f"allowed: {', '.join(allowed)}"
            )
        structure = None if config is None else config.controller.structure
        if (
            name in ("kp", "ki", "kd")
            and structure is not None
            and not STRUCTURES[structure].pid_gains
        ):
            others = ", ".join(p for p in _allowed(config) if p not in ("kp", "ki", "kd"))
            raise ConfigError(
                f"--vary item {raw!r} varies a PID gain, but controller.structure is "
                f"{structure!r}; allowed for it: {others}"
            )
        if config is not None:
            lo, hi = _range(item, config)
            constraint = _field_constraint(name, config)
            for end in (lo, hi):
                if not constraint.contains(end):
                    raise ConfigError(
                        f"--vary item {raw!r} reaches {name} = {end:g}, outside "
                        f"{constraint.describe()}"
                    )
        items.append(item)
    return tuple(items)


def _nominal(name: str, config: Config) -> float:
    truth = _truth_section(config)
    if truth is not None and name in truth_fields(config.plant.model):
        return float(getattr(truth, name))
    section = config.vehicle if name in VEHICLE_FIELDS else config.controller
    return float(getattr(section, name))


def _range(item: VaryItem, config: Config) -> tuple[float, float]:
    return item.bounds(_nominal(item.name, config))


def run_seeds(seed: int, n: int, start: int = 0, stop: int | None = None) -> np.ndarray:
    """The seeds of runs ``start … stop−1`` (all ``n`` by default) derived from ``seed``
    (see the module notes); a campaign's chunk takes its own without the others'.

    Examples
    --------
    >>> s = run_seeds(0, 3)
    >>> s.dtype, bool(np.array_equal(s, run_seeds(0, 3))), len(set(s.tolist()))
    (dtype('int64'), True, 3)
    >>> bool(np.array_equal(run_seeds(0, 3, 1, 3), s[1:]))
    True
    """
    stop = n if stop is None else stop
    root = np.random.SeedSequence(seed).spawn(2)[0]
    # the children root.spawn(n)[start:stop] would be, made directly (each is its spawn key)
    words = [
        np.random.SeedSequence(
            root.entropy, spawn_key=(*root.spawn_key, i), pool_size=root.pool_size
        ).generate_state(1, np.uint64)[0]
        for i in range(start, stop)
    ]
    return (np.array(words, dtype=np.uint64) >> np.uint64(1)).astype(np.int64)


def sample_parameters(
    config: Config,
    n: int,
    items: Sequence[VaryItem],
    start: int = 0,
    stop: int | None = None,
) -> dict[str, np.ndarray]:
    """The sampled values of the varied parameters of runs ``start … stop−1`` (all ``n`` by
    default), ``name → (stop − start,)`` (see the module notes).

    A chunk's values are those of the whole campaign's draw: the generator is advanced
    past the draws of the runs before it (one 64-bit word per uniform), so a campaign's
    chunks need not hold each other's samples.

    Examples
    --------
    >>> items = parse_vary("a2=±20%")
    >>> whole = sample_parameters(Config(), 10, items)["a2"]
    >>> bool(np.array_equal(sample_parameters(Config(), 10, items, 4, 7)["a2"], whole[4:7]))
    True
    """
    stop = n if stop is None else stop
    param_root = np.random.SeedSequence(config.sensor.seed).spawn(2)[1]
    k = len(VARY_FIELDS)

    def uniforms(skip: int, shape: tuple[int, int]) -> np.ndarray:
        bits = np.random.PCG64(param_root)  # default_rng's, made here to be advanced
        bits.advance(skip)
        return np.random.Generator(bits).uniform(-1.0, 1.0, shape)

    u = uniforms(k * start, (stop - start, k))
    own = truth_fields(config.plant.model)
    if own and any(item.name in own for item in items):  # after the campaign's (n, k)
        u = np.hstack([u, uniforms(k * n + len(own) * start, (stop - start, len(own)))])
    columns = (*VARY_FIELDS, *own)
    out: dict[str, np.ndarray] = {}
    for item in items:
        lo, hi = _range(item, config)
        col = u[:, columns.index(item.name)]
        out[item.name] = 0.5 * (lo + hi) + 0.5 * (hi - lo) * col
    return out


def truth_rows(config: Config, samples: dict[str, np.ndarray], n: int) -> np.ndarray | None:
    """Each run's nonlinear truth plant as its row of numbers
    (:meth:`~depth_design.model.truth.TruthModel.row`), with the sampled coefficients; None
    for the linear truth (whose runs' plants are the rows of ``[vehicle]`` parameters)."""
    if config.plant.linear:
        return None
    truth = TRUTH_MODELS[config.plant.model]
    name = truth.sections[0]
    section = getattr(config, name)
    varied = [k for k in truth_fields(config.plant.model) if k in samples]
    nominal = truth.row(config.sections(), config.plant)
    if not varied:
        return np.tile(nominal, (n, 1))
    rows = np.empty((n, nominal.shape[0]))
    sections = dict(config.sections())
    for i in range(n):
        sections[name] = dataclasses.replace(section, **{k: float(samples[k][i]) for k in varied})
        rows[i] = truth.referred(truth.row(sections, config.plant), nominal)
    return rows
