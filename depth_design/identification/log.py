"""Trial logs: the CSV format of an identification experiment, read, checked and written.

A log is a CSV file whose header names the columns ``t, delta_cmd, z, theta, q``
(in any order; other columns are ignored), one sample a row, in SI units and the
marine convention (:mod:`depth_design.model.conventions`): time ``t`` [s], the
stern-plane command ``delta_cmd`` [rad], depth ``z`` [m] positive down, pitch
``theta`` [rad] positive nose up and pitch rate ``q`` [rad/s]. A missing sample of
``z``, ``theta`` or ``q`` is an empty cell (or ``nan``); ``t`` and ``delta_cmd``
have no missing samples.

:func:`read_log` checks, in this order, and raises a one-line
:class:`~depth_design.core.errors.ConfigError` naming the file, the column, the
line and the value on the first problem:

* the file can be read as UTF-8 text and has a header with every required column;
* every cell of a required column is a number (or, for ``z``, ``theta``, ``q``, empty);
* there are at least :data:`MIN_SAMPLES` samples;
* ``t`` and ``delta_cmd`` are finite, and ``z``, ``theta``, ``q`` finite or missing;
* ``t`` is strictly increasing and uniform: every step within
  :data:`UNIFORM_TOLERANCE` (relative) of the median step;
* no column of ``z``, ``theta``, ``q`` is missing throughout;
* ``delta_cmd`` excites the model: its standard deviation is at least
  :data:`MIN_INPUT_STD` and it crosses its mean at least :data:`MIN_INPUT_CROSSINGS`
  times (a crossing is counted when it goes from above ``mean + 0.1·std`` to below
  ``mean − 0.1·std`` or back, so that noise about a constant command does not count).

:class:`TrialLog` holds the checked samples with the outputs in the design model's
convention; :func:`write_log` writes the same format whole (temporary file, then rename).

Examples
--------
>>> import tempfile, pathlib
>>> import numpy as np
>>> path = pathlib.Path(tempfile.mkdtemp()) / "trial.csv"
>>> t = np.arange(300) * 0.1
>>> delta = 0.05 * np.sign(np.sin(0.7 * t) + 0.1)
>>> y = np.column_stack([0.1 * t, 0.02 * np.cos(t), -0.02 * np.sin(t)])
>>> y[5, 1] = np.nan  # one missing pitch sample
>>> write_log(path, t, delta, y)
>>> log = read_log(path)
>>> log.n, log.ts, log.missing
(300, 0.1, {'z': 0, 'theta': 1, 'q': 0})
>>> float(log.y[0, 1]), round(float(log.y[1, 2]), 6)  # theta, q: the design convention
(-0.02, 0.001997)
>>> _ = path.write_text(path.read_text().replace("0.05", "x", 1))
>>> read_log(path)
Traceback (most recent call last):
...
depth_design.core.errors.ConfigError: log '...trial.csv', line 2, column 'delta_cmd': 'x' is ...
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import ConfigError
from ..core.files import read_text, write_text_atomic
from ..core.validation import Array, PathLike, checked
from ..model.conventions import to_design, to_marine

__all__ = [
    "COLUMNS",
    "MIN_INPUT_CROSSINGS",
    "MIN_INPUT_STD",
    "MIN_SAMPLES",
    "OUTPUTS",
    "UNIFORM_TOLERANCE",
    "TrialLog",
    "check_log",
    "input_crossings",
    "read_log",
    "write_log",
]

#: The columns a log must have, in the order :func:`write_log` writes them.
COLUMNS = ("t", "delta_cmd", "z", "theta", "q")
#: The measured outputs, in the order of :attr:`TrialLog.y`.
OUTPUTS = ("z", "theta", "q")
#: Fewest samples a log may have.
MIN_SAMPLES = 200
#: Largest deviation of a time step from the median step, relative to it.
UNIFORM_TOLERANCE = 1e-6
#: Smallest standard deviation of ``delta_cmd`` [rad] (0.057°).
MIN_INPUT_STD = 1e-3
#: Fewest crossings of ``delta_cmd`` about its mean (two doublets make three).
MIN_INPUT_CROSSINGS = 3
#: Half-width of the dead band of a crossing, relative to the standard deviation.
_HYSTERESIS = 0.1


def _name(source: str | Path | None) -> str:
    return "log" if source is None else f"log {str(source)!r}"


def input_crossings(delta_cmd: np.ndarray) -> int:
    """How many times ``delta_cmd`` crosses its mean, with a dead band of ±0.1 std.

    A crossing is a passage from above ``mean + 0.1·std`` to below ``mean − 0.1·std``
    or back; samples inside the band do not count.

    Examples
    --------
    >>> input_crossings(np.array([0.0, 1.0, 1.0, -1.0, -1.0, 0.0, 1.0, -1.0]))
    3
    """
    d = np.asarray(delta_cmd, dtype=float)
    d = d - d.mean()
    band = _HYSTERESIS * d.std()
    side = np.where(d > band, 1, np.where(d < -band, -1, 0))
    side = side[side != 0]
    return int(np.count_nonzero(side[1:] != side[:-1]))


def check_log(
    t: np.ndarray,
    delta_cmd: np.ndarray,
    y: np.ndarray,
    source: str | Path | None = None,
    line_offset: int = 2,
) -> float:
    """Check a log's samples (see the module's description) and return its sampling time.

    Parameters
    ----------
    t, delta_cmd : ndarray, shape (n,)
        Times [s] and commands [rad].
    y : ndarray, shape (n, 3)
        ``z, theta, q`` (NaN for a missing sample), in either convention.
    source : str or Path, optional
        The file, named in the messages.
    line_offset : int
        Line of the file that holds sample 0 (2: the line after the header).

    Returns
    -------
    float
        The sampling time ``(t[-1] − t[0]) / (n − 1)`` [s].

    Raises
    ------
    ConfigError
        On the first problem, in one line.
    """
    who = _name(source)
    n = t.shape[0]
    if n < MIN_SAMPLES:
        raise ConfigError(f"{who} has {n} samples; identification needs at least {MIN_SAMPLES}")
    for col, values in (("t", t), ("delta_cmd", delta_cmd)):
        rule = "a finite number in every row (no missing samples)"
        _refuse_first_cell(who, line_offset, col, values, ~np.isfinite(values), rule)
    for j, col in enumerate(OUTPUTS):
        rule = "a finite number, or empty for a missing sample"
        _refuse_first_cell(who, line_offset, col, y[:, j], np.isinf(y[:, j]), rule)
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0.0)
    if bad.size:
        k = int(bad[0]) + 1
        raise ConfigError(
            f"{who}, line {k + line_offset}, column 't': {float(t[k])!r} after "
            f"{float(t[k - 1])!r}; "
            "t must be strictly increasing"
        )
    step = float(np.median(dt))
    deviation = np.abs(dt - step) / step
    worst = int(np.argmax(deviation))
    if deviation[worst] > UNIFORM_TOLERANCE:
        raise ConfigError(
            f"{who}, line {worst + 1 + line_offset}, column 't': a step of {float(dt[worst])!r} s "
            f"against the median step {step!r} s (relative deviation {deviation[worst]:.3g}); "
            f"t must be uniformly sampled to within {UNIFORM_TOLERANCE:g} of the median step"
        )
    for j, col in enumerate(OUTPUTS):
        if not np.isfinite(y[:, j]).any():
            raise ConfigError(
                f"{who}, column {col!r}: every sample is missing; at least some of each of "
                f"{', '.join(OUTPUTS)} must be measured"
            )
    std = float(np.std(delta_cmd))
    if std < MIN_INPUT_STD:
        raise ConfigError(
            f"{who}, column 'delta_cmd': the input does not excite the model: its standard "
            f"deviation is {std:.3g} rad, below the least allowed {MIN_INPUT_STD:g} rad "
            f"({math.degrees(MIN_INPUT_STD):.3g}°)"
        )
    crossings = input_crossings(delta_cmd)
    if crossings < MIN_INPUT_CROSSINGS:
        raise ConfigError(
            f"{who}, column 'delta_cmd': the input does not excite the model: it crosses "
            f"its mean {crossings} times, fewer than the least allowed {MIN_INPUT_CROSSINGS} "
            f"(a step or a single doublet is not enough; fly a PRBS or repeated doublets)"
        )
    return float((t[-1] - t[0]) / (n - 1))


def _cell(value: float) -> str:
    return "an empty cell" if math.isnan(value) else repr(float(value))


def _refuse_first_cell(
    who: str, line_offset: int, col: str, values: np.ndarray, bad: np.ndarray, rule: str
) -> None:
    """A one-line error naming the first cell of column ``col`` where ``bad`` holds."""
    rows = np.flatnonzero(bad)
    if rows.size:
        k = int(rows[0])
        raise ConfigError(
            f"{who}, line {k + line_offset}, column {col!r}: {_cell(values[k])} is not "
            f"allowed; {col} must be {rule}"
        )


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class TrialLog:
    """A checked trial log: samples of the command and of the design model's outputs.

    Build one with :func:`read_log` or :meth:`from_arrays` (which check the samples);
    the constructor itself checks the shapes only.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    ts : float
        Sampling time [s].
    delta_cmd : ndarray, shape (n,)
        Stern-plane command [rad].
    y : ndarray, shape (n, 3)
        ``z, theta, q`` in the design model's convention (pitch and pitch rate positive
        nose down), NaN for a missing sample.
    path : str or None
        The file it was read from.
    """

    t: np.ndarray
    ts: float
    delta_cmd: np.ndarray
    y: np.ndarray
    path: str | None = None

    def __post_init__(self) -> None:
        t, d, y = _readonly(self.t), _readonly(self.delta_cmd), _readonly(self.y)
        if t.ndim != 1 or d.shape != t.shape or y.shape != (t.size, 3):
            raise ConfigError(
                f"TrialLog: t and delta_cmd must have shape (n,) and y shape (n, 3); got "
                f"{t.shape}, {d.shape} and {y.shape}"
            )
        if not (math.isfinite(self.ts) and self.ts > 0):
            raise ConfigError(f"TrialLog: ts must be a positive float; got {self.ts!r}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "delta_cmd", d)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "ts", float(self.ts))

    @classmethod
    def from_arrays(
        cls,
        t: np.ndarray,
        delta_cmd: np.ndarray,
        y_marine: np.ndarray,
        path: str | Path | None = None,
    ) -> TrialLog:
        """A log from arrays in the marine convention, checked as :func:`read_log` checks
        a file (``path`` is named in the messages)."""
        t = np.asarray(t, dtype=float)
        d = np.asarray(delta_cmd, dtype=float)
        y = np.asarray(y_marine, dtype=float)
        if t.ndim != 1 or d.shape != t.shape or y.shape != (t.size, 3):
            raise ConfigError(
                f"TrialLog.from_arrays: t and delta_cmd must have shape (n,) and y_marine "
                f"shape (n, 3); got {t.shape}, {d.shape} and {y.shape}"
            )
        ts = check_log(t, d, y, path)
        return cls(
            t=t, ts=ts, delta_cmd=d, y=to_design(y), path=None if path is None else str(path)
        )

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """``t[-1] − t[0]`` [s]."""
        return float(self.t[-1] - self.t[0])

    @property
    def missing(self) -> dict[str, int]:
        """Missing samples of each output."""
        return {c: int(np.count_nonzero(np.isnan(self.y[:, j]))) for j, c in enumerate(OUTPUTS)}

    @property
    def y_marine(self) -> np.ndarray:
        """``z, theta, q`` in the marine convention, as in the file."""
        return to_marine(self.y)

    def __repr__(self) -> str:
        where = f" from {self.path!r}" if self.path else ""
        return (
            f"TrialLog({self.n} samples at ts = {self.ts:g} s, {self.duration:g} s{where}; "
            f"missing {self.missing})"
        )


def _parse(text: str, who: str) -> tuple[dict[str, np.ndarray], int]:
    rows = csv.reader(io.StringIO(text))
    header: list[str] | None = None
    header_line = 0
    for line_no, row in enumerate(rows, start=1):
        if any(cell.strip() for cell in row):
            header, header_line = [c.strip() for c in row], line_no
            break
    if header is None:
        raise ConfigError(f"{who} is empty; it must start with a header naming the columns "
                          f"{', '.join(COLUMNS)}")  # fmt: skip
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise ConfigError(
            f"{who}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)}; "
            f"the header must name {', '.join(COLUMNS)} (found {', '.join(header) or 'none'})"
        )
    for c in COLUMNS:
        if header.count(c) > 1:
            raise ConfigError(f"{who}: column {c!r} appears {header.count(c)} times in the header")
    index = {c: header.index(c) for c in COLUMNS}
    width = max(index.values()) + 1
    values: dict[str, list[float]] = {c: [] for c in COLUMNS}
    first_line = header_line + 1
    for line_no, row in enumerate(rows, start=header_line + 1):
        if not any(cell.strip() for cell in row):
            if not values["t"]:
                first_line = line_no + 1
                continue
            raise ConfigError(
                f"{who}, line {line_no}: an empty row inside the data; a missing sample is "
                "an empty cell of z, theta or q, not an empty row"
            )
        if len(row) < width:
            raise ConfigError(
                f"{who}, line {line_no}: {len(row)} cells, but the header puts column "
                f"{header[width - 1]!r} in cell {width}"
            )
        for c, j in index.items():
            cell = row[j].strip()
            if cell == "":
                values[c].append(math.nan)
                continue
            try:
                values[c].append(float(cell))
            except ValueError:
                shown = cell if len(cell) <= 40 else cell[:37] + "..."
                allowed = (
                    "it must be a number [SI units]"
                    if c in ("t", "delta_cmd")
                    else "it must be a number [SI units], or empty for a missing sample"
                )
                raise ConfigError(
                    f"{who}, line {line_no}, column {c!r}: {shown!r} is not a number; {allowed}"
                ) from None
    return {c: np.array(v, dtype=float) for c, v in values.items()}, first_line


@checked(path=PathLike())
def read_log(path: str | Path) -> TrialLog:
    """Read and check a trial log (see the module's description for the format and checks).

    Parameters
    ----------
    path : str or Path
        The CSV file.

    Returns
    -------
    TrialLog
        Its samples, the outputs in the design model's convention.

    Raises
    ------
    ConfigError
        On the first problem, one line naming the file, the column, the line and the value.
    """
    p = Path(path)
    who = _name(p)
    text = read_text(p, who, "utf-8-sig")
    try:
        columns, first_line = _parse(text, who)
    except csv.Error as exc:
        raise ConfigError(f"{who} is not a valid CSV file: {exc}") from None
    t, d = columns["t"], columns["delta_cmd"]
    y = np.column_stack([columns[c] for c in OUTPUTS])
    ts = check_log(t, d, y, p, first_line)
    return TrialLog(t=t, ts=ts, delta_cmd=d, y=to_design(y), path=str(p))


def _fmt(x: float) -> str:
    return "" if math.isnan(x) else repr(float(x))


@checked(
    path=PathLike(),
    t=Array((None,)),
    delta_cmd=Array((None,)),
    y_marine=Array((None, 3), finite=False),
)
def write_log(
    path: str | Path, t: np.ndarray, delta_cmd: np.ndarray, y_marine: np.ndarray
) -> None:
    """Write a trial log in the format :func:`read_log` reads, whole (temporary file, rename).

    Parameters
    ----------
    path : str or Path
        The CSV file.
    t, delta_cmd : ndarray, shape (n,)
        Times [s] and commands [rad], finite.
    y_marine : ndarray, shape (n, 3)
        ``z, theta, q`` in the marine convention; NaN is written as an empty cell (missing).

    Raises
    ------
    ConfigError
        When the shapes do not agree.
    """
    n = t.shape[0]
    if delta_cmd.shape != (n,) or y_marine.shape != (n, 3):
        raise ConfigError(
            f"write_log: t and delta_cmd must have shape (n,) and y_marine shape (n, 3); got "
            f"{t.shape}, {delta_cmd.shape} and {y_marine.shape}"
        )
    lines = [",".join(COLUMNS)]
    for k in range(n):
        lines.append(
            f"{_fmt(t[k])},{_fmt(delta_cmd[k])},{_fmt(y_marine[k, 0])},"
            f"{_fmt(y_marine[k, 1])},{_fmt(y_marine[k, 2])}"
        )
    write_text_atomic(Path(path), "\n".join(lines) + "\n")
