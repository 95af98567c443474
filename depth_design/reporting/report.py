"""A self-contained HTML report: sections of text, tables and figures in one file.

:class:`Report` collects :class:`Section` objects; each holds blocks of text,
preformatted text, tables and figures. Figures are matplotlib figures rendered
from memory to PNG and embedded as base64 ``data:`` URIs, so the HTML file
(rendered from the Jinja2 template ``templates/report.html.j2``) needs nothing
beside it. :meth:`Report.save` refuses to replace an existing file unless
``overwrite=True``.

:func:`~depth_design.reporting.design_report.design_report` builds the
loop-shaping report of a design from the library's analysis.

Examples
--------
>>> from matplotlib.figure import Figure
>>> report = Report("A design", subtitle="checked")
>>> section = report.add_section("Summary", status="pass")
>>> section.add_text("All loops are stable.")
>>> section.add_table(["loop", "stable"], [["continuous", Cell("yes", "pass")]])
>>> fig = Figure(figsize=(2, 1))
>>> _ = fig.add_subplot().plot([0, 1], [0, 1])
>>> section.add_figure(fig, "A line.")
>>> html = report.to_html()
>>> html.startswith("<!DOCTYPE html>"), html.count('class="report-figure"')
(True, 1)
>>> [s.id for s in report.sections]
['summary']
"""

from __future__ import annotations

import base64
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import jinja2

from ..core.errors import ConfigError, OutputExistsError
from ..core.files import write_text_atomic
from ..core.version import __version__
from .outputs import figure_png

__all__ = [
    "Cell",
    "CodeBlock",
    "FigureBlock",
    "Report",
    "Section",
    "TableBlock",
    "TextBlock",
]

Status = Literal["pass", "fail", "info"]
STATUSES = ("pass", "fail", "info")

#: Resolution of the embedded figures [dots per inch].
FIGURE_DPI = 100


@dataclass(frozen=True)
class Cell:
    """A table cell: its text and an optional CSS class (``"pass"``, ``"fail"``, ``"num"``)."""

    text: str
    css: str = ""


@dataclass(frozen=True)
class TextBlock:
    """A paragraph of plain text (escaped in the HTML)."""

    text: str
    css: str = ""
    kind: str = field(default="text", init=False)


@dataclass(frozen=True)
class CodeBlock:
    """Preformatted text, such as a TOML configuration; folded under ``summary`` when given."""

    text: str
    summary: str = ""
    kind: str = field(default="code", init=False)


@dataclass(frozen=True)
class TableBlock:
    """A table: a header row and rows of :class:`Cell`."""

    header: tuple[str, ...]
    rows: tuple[tuple[Cell, ...], ...]
    caption: str = ""
    kind: str = field(default="table", init=False)


@dataclass(frozen=True)
class FigureBlock:
    """A figure rendered to PNG, with its caption and pixel size."""

    png: bytes
    caption: str
    alt: str
    width: int
    height: int
    kind: str = field(default="figure", init=False)

    @property
    def png_base64(self) -> str:
        return base64.b64encode(self.png).decode("ascii")


Block = TextBlock | CodeBlock | TableBlock | FigureBlock


def _cell(value: Any) -> Cell:
    if isinstance(value, Cell):
        return value
    if isinstance(value, float):
        return Cell(f"{value:.4g}", "num")
    if isinstance(value, int) and not isinstance(value, bool):
        return Cell(str(value), "num")
    return Cell(str(value))


def _png_size(png: bytes) -> tuple[int, int]:
    """Width and height of a PNG from its IHDR chunk (bytes 16–24)."""
    return int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")


@dataclass
class Section:
    """One titled part of a report, with an optional pass/fail/info badge.

    Attributes
    ----------
    title : str
        Heading, also shown in the report's navigation bar.
    id : str
        HTML anchor, unique within the report.
    status : str or None
        ``"pass"``, ``"fail"``, ``"info"`` or None (no badge).
    blocks : list
        The section's content, in order.
    """

    title: str
    id: str
    status: str | None = None
    blocks: list[Block] = field(default_factory=list)

    def add_text(self, text: str, *, note: bool = False) -> None:
        """Append a paragraph (``note=True`` renders it small and grey)."""
        self.blocks.append(TextBlock(text, "note" if note else ""))

    def add_code(self, text: str, *, summary: str = "") -> None:
        """Append preformatted text (folded, with ``summary`` as its handle, when given)."""
        self.blocks.append(CodeBlock(text, summary))

    def add_table(self, header: list[str], rows: list[list[Any]], caption: str = "") -> None:
        """Append a table; floats are shown to 4 significant digits, right-aligned.

        Raises
        ------
        ConfigError
            When a row does not have one cell per header column.
        """
        cells = tuple(tuple(_cell(v) for v in row) for row in rows)
        for i, row in enumerate(cells):
            if len(row) != len(header):
                raise ConfigError(
                    f"table row {i} must have {len(header)} cells (one per column); got {len(row)}"
                )
        self.blocks.append(TableBlock(tuple(header), cells, caption))

    def add_figure(self, fig: Any, caption: str, *, alt: str | None = None) -> None:
        """Render a matplotlib figure to PNG in memory and append it."""
        png = figure_png(fig, dpi=FIGURE_DPI)
        width, height = _png_size(png)
        self.blocks.append(FigureBlock(png, caption, alt or caption, width, height))

    @property
    def figures(self) -> list[FigureBlock]:
        return [b for b in self.blocks if isinstance(b, FigureBlock)]


def _slug(title: str) -> str:
    slug = re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")
    return slug or "section"


class Report:
    """An HTML report built section by section and written as one self-contained file.

    Parameters
    ----------
    title : str
        The report's title (page title and header).
    subtitle : str, optional
        A line under the title.
    """

    def __init__(self, title: str, *, subtitle: str = "") -> None:
        self.title = title
        self.subtitle = subtitle
        self.sections: list[Section] = []

    def add_section(self, title: str, *, status: str | None = None) -> Section:
        """Append a new, empty section and return it.

        Raises
        ------
        ConfigError
            On a status other than ``"pass"``, ``"fail"``, ``"info"`` or None.
        """
        if status is not None and status not in STATUSES:
            raise ConfigError(
                f"section status must be one of {', '.join(map(repr, STATUSES))} or None; "
                f"got {status!r}"
            )
        base = _slug(title)
        taken = {s.id for s in self.sections}
        sid, n = base, 2
        while sid in taken:
            sid, n = f"{base}-{n}", n + 1
        section = Section(title=title, id=sid, status=status)
        self.sections.append(section)
        return section

    def section(self, title: str) -> Section:
        """The section with this title.

        Raises
        ------
        KeyError
            When there is none.
        """
        for s in self.sections:
            if s.title == title:
                return s
        raise KeyError(title)

    @property
    def figures(self) -> list[FigureBlock]:
        """Every figure of the report, in order."""
        return [f for s in self.sections for f in s.figures]

    def to_html(self) -> str:
        """The whole report as one HTML document (figures embedded, no external resources)."""
        env = jinja2.Environment(
            loader=jinja2.PackageLoader("depth_design.reporting", "templates"),
            autoescape=True,
            undefined=jinja2.StrictUndefined,
            keep_trailing_newline=True,
        )
        return env.get_template("report.html.j2").render(report=self, version=__version__)

    def save(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write :meth:`to_html` to ``path`` whole (temporary file, then rename).

        Raises
        ------
        OutputExistsError
            ``path`` exists and ``overwrite`` is false.
        """
        path = Path(path)
        if path.exists() and not overwrite:
            raise OutputExistsError(
                f"{str(path)!r} already exists; pass overwrite=True (--force) to replace it"
            )
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, self.to_html())
        return path

    def __repr__(self) -> str:
        titles = ", ".join(s.title for s in self.sections)
        return f"Report({self.title!r}, sections=[{titles}])"

    def _repr_html_(self) -> str:
        return self.to_html()
