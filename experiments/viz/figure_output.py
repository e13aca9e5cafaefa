"""How figures are written: file format, resolution and the paper style, one place for every command.

:class:`FigureOptions` is what ``--format``, ``--dpi`` (and, for ``gradedge figures``,
``--caption-in-figure``) resolve to; :func:`add_figure_arguments` adds the first two to
any subcommand that draws (``figures``, ``repeatability``), :func:`figure_options`
reads them back, and :func:`save_figure` writes a figure with them.  Saved files are
deterministic: the PDF carries no creation date, the SVG no date and fixed element
ids, so the same figure gives the same bytes.

Importing this module is cheap; matplotlib is imported inside the functions.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from gradedge.errors import GradedgeError

__all__ = ["FORMATS", "DEFAULT_DPI", "DPI_RANGE", "FigureError", "FigureOptions", "add_figure_arguments",
           "figure_options", "save_figure", "paper_style", "TEXT_WIDTH_IN"]

FORMATS = ("png", "pdf", "svg")
DEFAULT_DPI = 300
#: The repeatability runs' own figures: diagnostics looked at on a screen, and drawn in
#: every default run (issue 11's 2 s), so 150 dpi unless ``--dpi`` asks for more.
RUN_DPI = 150
#: Accepted ``--dpi``: below 50 a figure's 7-pt text is unreadable, above 1200 a 6.5-inch PNG passes 60 MB.
DPI_RANGE = (50, 1200)
#: Width of a full-width figure (inches): a two-column paper's text width.
TEXT_WIDTH_IN = 6.5


class FigureError(GradedgeError):
    """A figure option that cannot be used; the message names the option and what it takes."""


@dataclass(frozen=True)
class FigureOptions:
    """How figures are written.

    format : "png", "pdf" or "svg".
    dpi : int in :data:`DPI_RANGE`, dots per inch of a PNG (written into its pHYs
        chunk); in a PDF or SVG only rasterised parts use it.
    caption_in_figure : draw the caption under the figure as well as writing it to
        ``captions.md`` (default: ``captions.md`` only).
    """

    format: str = "png"
    dpi: int = DEFAULT_DPI
    caption_in_figure: bool = False

    def __post_init__(self):
        if not isinstance(self.format, str) or self.format.lower() not in FORMATS:
            raise FigureError(f"figure format: expected one of {', '.join(FORMATS)}, got {self.format!r}")
        object.__setattr__(self, "format", self.format.lower())
        dpi = self.dpi
        if isinstance(dpi, str):
            try:
                dpi = int(dpi.strip())
            except ValueError:
                raise FigureError(f"figure dpi: expected a whole number of dots per inch, got {self.dpi!r}") from None
        elif isinstance(dpi, float) and dpi.is_integer():
            dpi = int(dpi)
        if isinstance(dpi, bool) or not isinstance(dpi, int):
            raise FigureError(f"figure dpi: expected a whole number of dots per inch, got {self.dpi!r}")
        if not DPI_RANGE[0] <= dpi <= DPI_RANGE[1]:
            raise FigureError(f"figure dpi: expected {DPI_RANGE[0]} to {DPI_RANGE[1]}, got {dpi}")
        object.__setattr__(self, "dpi", dpi)
        if not isinstance(self.caption_in_figure, bool):
            raise FigureError(f"caption_in_figure: expected true or false, got {self.caption_in_figure!r}")

    @property
    def suffix(self) -> str:
        return "." + self.format

    def to_dict(self) -> dict:
        return {"format": self.format, "dpi": self.dpi, "caption_in_figure": self.caption_in_figure}


def add_figure_arguments(parser, caption: bool = False, default_dpi: int = DEFAULT_DPI) -> None:
    """Add ``--format`` and ``--dpi`` (and ``--caption-in-figure`` if ``caption``) to ``parser``.

    The values are checked by :class:`FigureOptions` (a :class:`FigureError`: one line
    and exit 2), not by argparse, so a config file and the flags give the same message.
    Their defaults are None: "not given", so a config file's value stands.
    """
    parser.add_argument("--format", default=None, metavar="|".join(FORMATS),
                        help="file format of the figures (default png)")
    parser.add_argument("--dpi", default=None, metavar="N",
                        help=f"resolution of PNG figures in dots per inch, {DPI_RANGE[0]}-{DPI_RANGE[1]} "
                             f"(default {default_dpi})")
    if caption:
        parser.add_argument("--caption-in-figure", action="store_true", default=None,
                            help="also draw each caption under its figure (default: captions.md only)")


def figure_options(args, base: FigureOptions | None = None) -> FigureOptions:
    """The :class:`FigureOptions` of parsed arguments, over ``base`` (default the defaults);
    a ``ValueError`` for figure options beside ``--no-figures`` (they would set nothing)."""
    base = base or FigureOptions()
    if getattr(args, "no_figures", False):
        given = [f"--{flag.replace('_', '-')}" for flag in ("format", "dpi", "caption_in_figure")
                 if getattr(args, flag, None) not in (None, False)]
        if given:
            raise ValueError(f"{' and '.join(given)} set{'s' if len(given) == 1 else ''} the figures, and "
                             f"--no-figures draws none: drop one of them")
    return FigureOptions(format=base.format if getattr(args, "format", None) is None else args.format,
                         dpi=base.dpi if getattr(args, "dpi", None) is None else args.dpi,
                         caption_in_figure=base.caption_in_figure if not getattr(args, "caption_in_figure", None)
                         else True)


#: The paper style: 8-pt text on a figure drawn at its printed size (:data:`TEXT_WIDTH_IN` wide).
PAPER_RC = {
    "font.size": 8.0, "axes.titlesize": 8.0, "axes.labelsize": 8.0, "xtick.labelsize": 7.0,
    "ytick.labelsize": 7.0, "legend.fontsize": 6.5, "legend.framealpha": 0.9, "legend.borderpad": 0.3,
    "legend.handlelength": 1.6, "axes.linewidth": 0.6, "xtick.major.width": 0.6, "ytick.major.width": 0.6,
    "xtick.major.size": 2.5, "ytick.major.size": 2.5, "lines.linewidth": 0.9, "grid.linewidth": 0.4,
    "lines.markersize": 5.0, "savefig.pad_inches": 0.02, "mathtext.fontset": "dejavusans",
}


@contextmanager
def paper_style():
    """matplotlib rc settings of :data:`PAPER_RC` for the drawing and saving done inside."""
    import matplotlib

    with matplotlib.rc_context(PAPER_RC):
        yield


def save_figure(fig, stem: str | Path, options: FigureOptions | None = None) -> Path:
    """Write ``fig`` as ``stem`` + the format's suffix; returns the path.

    Cropped to the drawn content (``bbox_inches="tight"``).  PDF fonts are embedded as
    TrueType (type 42, which journals ask for); PDF and SVG carry no date, and SVG ids
    come from a fixed salt, so the bytes are the same on every run.
    """
    import matplotlib

    options = options or FigureOptions()
    path = Path(str(stem) + options.suffix)
    metadata = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}.get(options.format)
    with matplotlib.rc_context({"svg.hashsalt": "gradedge", "pdf.fonttype": 42}):
        fig.savefig(path, format=options.format, dpi=options.dpi, bbox_inches="tight", metadata=metadata)
    return path
