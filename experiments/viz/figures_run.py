"""The run of ``gradedge figures``: every figure of :mod:`gradedge.experiments.viz.figures`
drawn and written with its captions.

:func:`make_figures` computes the figures' data (:func:`~gradedge.experiments.viz.figures.figure_data`),
draws them (:func:`~gradedge.experiments.viz.figure_render.render`) and writes the images, their data and
``captions.md``/``captions.json``; :class:`FiguresConfig` is what a run makes (seed,
detector, output options), read from TOML by :func:`load_figures_config`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from gradedge.experiments.viz.figure_render import caption_text, render
from gradedge.experiments.viz.figures import FigureData, figure_data, paper_detector

__all__ = ["FiguresConfig", "load_figures_config", "make_figures"]


def _file_name(fd, options) -> str:
    return f"{fd.stem}{options.suffix}"


def _captions_md(data: list[FigureData], records: list[dict], config, prov: dict) -> str:
    """captions.md from the figures and their JSON-clean caption records (as in captions.json)."""
    import json

    from gradedge.experiments.config import dump_toml

    git = prov.get("git") or {}
    commit = (git.get("commit") or "unknown") + (" (with local changes)" if git.get("dirty") else "")
    lines = ["# Figures of Adams, reproduced in simulation", "",
             f"Made by `gradedge figures` (`gradedge.experiments.viz.figures_run.make_figures`), seed {config.seed}, "
             f"gradedge {prov.get('gradedge_version')} ({prov.get('kernel')} kernel), git commit {commit}. "
             "Each entry gives the figure's caption — the paper's, then how this one was made — and the scene, "
             "pose, resolved ladar settings (`gradedge.sim.LadarConfig.to_dict()`), "
             "detector settings and random stream "
             "that made it; the data drawn is in the `.npz` beside each figure. The images carry no caption "
             + ("(here they do: `--caption-in-figure`)." if config.output.caption_in_figure else
                "(`--caption-in-figure` draws it under each)."), "",
             "The config of this run (`config.toml`; `gradedge figures --config` takes it back):", "",
             "```toml", dump_toml(config.to_dict()).rstrip(), "```", ""]
    for fd, cap in zip(data, records):
        head, body = caption_text(fd).split("\n", 1)
        lines += [f"## Fig. {fd.spec.number} — `{cap['file']}`", "", head, "", body, ""]
        if cap.get("object_mapping"):
            lines += ["Object letters: " + cap["object_mapping"], ""]
        rest = {k: v for k, v in cap.items() if k not in ("figure", "file", "paper_caption", "note",
                                                           "object_mapping")}
        lines += ["```json", json.dumps(rest, indent=2, ensure_ascii=False), "```", ""]
    return "\n".join(lines)


def make_figures(out_dir: Path, seed: int | None = None, progress=None, detector=None, options=None,
                 config: "FiguresConfig | None" = None, data: list | None = None) -> list[Path]:
    """Write Figs. 3–12 (image + npz), ``captions.md`` and ``captions.json`` into ``out_dir``.

    Parameters
    ----------
    out_dir : Path
        Existing or new folder.
    seed, detector, options
        Seed of the noisy scans (see the module docstring), detector
        (:class:`gradedge.experiments.config.DetectorConfig`, default :func:`paper_detector`) and
        :class:`gradedge.experiments.viz.figure_output.FigureOptions`; each overrides ``config``'s.
    config : FiguresConfig or None
        All three at once (default :class:`FiguresConfig()`).
    progress : callable or None
        Called with a step count: once per figure simulated and once per figure drawn
        (``2 * len(FIGURES)`` in all).
    data : list of FigureData or None
        Already made by :func:`figure_data` with the same seed and detector (then
        ``progress`` sees only the drawing); a subset writes only those figures.

    Returns
    -------
    list of Path
        The files written, figures in order (image then npz), then the captions.
    """
    import dataclasses
    import json

    import numpy as np

    from gradedge.experiments.viz.figure_output import paper_style, save_figure
    from gradedge.experiments.results import provenance, write_json

    config = config or FiguresConfig()
    changes = {k: v for k, v in (("seed", seed), ("detector", detector), ("output", options)) if v is not None}
    config = dataclasses.replace(config, **changes) if changes else config
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if data is None:
        data = figure_data(config.seed, progress, config.detector)
    paths = []
    for fd in data:
        with paper_style():
            fig = render(fd, config.output)
            image = save_figure(fig, out_dir / fd.stem, config.output)
        npz = out_dir / f"{fd.stem}.npz"
        np.savez_compressed(npz, **{k: np.asarray(v) for k, v in fd.arrays.items()})
        paths += [image, npz]
        if progress is not None:
            progress(1)
    js = out_dir / "captions.json"
    prov = provenance()
    write_json(js, {"seed": config.seed, "config": config.to_dict(),
                    "provenance": {k: prov[k] for k in ("gradedge_version", "kernel", "git")},
                    "figures": [{**fd.caption, "file": _file_name(fd, config.output)} for fd in data]})
    # (write_json: NaN/inf -> null, numpy -> Python)
    records = json.loads(js.read_text(encoding="utf-8"))["figures"]
    md = out_dir / "captions.md"
    md.write_text(_captions_md(data, records, config, prov), encoding="utf-8")
    return paths + [md, js]


# --------------------------------------------------------------------------- config
def _figure_options_default():
    from gradedge.experiments.viz.figure_output import FigureOptions

    return FigureOptions()


@dataclass(frozen=True)
class FiguresConfig:
    """What ``gradedge figures`` makes: seed, detector and how the figures are written.

    As TOML (every key optional; ``config.toml`` of a figures run is one)::

        [figures]
        seed = 0                   # the noisy scans' seed (module docstring)
        format = "png"             # png | pdf | svg
        dpi = 300                  # PNG resolution, 50-1200
        caption_in_figure = false  # captions in captions.md only
        [detector]                 # as in the experiment config; default the gradient filter at gate 9
        gate = 9.0

    A ``[detector]`` table that names a detector without a gate takes that detector's own
    default gate, as ``--set detector.name=...`` does.
    """

    seed: int = 0
    detector: object = field(default_factory=paper_detector)
    output: object = field(default_factory=_figure_options_default)

    def __post_init__(self):
        from gradedge.experiments.config import ConfigError

        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"expected an integer >= 0, got {self.seed!r}", table="figures", key="seed")

    def to_dict(self) -> dict:
        return {"figures": {"seed": self.seed, **self.output.to_dict()},
                "detector": self.detector.table()}

    @classmethod
    def from_dict(cls, data: dict, source: str | None = None) -> "FiguresConfig":
        import dataclasses

        from gradedge.experiments.config import ConfigError, DetectorConfig, check_tables
        from gradedge.experiments.viz.figure_output import FigureError, FigureOptions

        check_tables(data, {"figures", "detector"}, source)
        fig = dict(data.get("figures", {}))
        known = {"seed", "format", "dpi", "caption_in_figure"}
        for key in fig:
            if key not in known:
                raise ConfigError(f"unknown key; expected one of {', '.join(sorted(known))}", file=source,
                                  table="figures", key=key)
        det = dict(data.get("detector", {}))
        dknown = {f.name for f in dataclasses.fields(DetectorConfig)}
        for key in det:
            if key not in dknown:
                raise ConfigError(f"unknown key; expected one of {', '.join(sorted(dknown))}", file=source,
                                  table="detector", key=key)
        base = {} if "name" in det else {k: v for k, v in dataclasses.asdict(paper_detector()).items()
                                         if v is not None}
        try:
            detector = DetectorConfig(**{**base, **det})
            output = FigureOptions(**{k: fig[k] for k in ("format", "dpi", "caption_in_figure") if k in fig})
            return cls(seed=fig.get("seed", 0), detector=detector, output=output)
        except FigureError as exc:
            raise ConfigError(str(exc), file=source, table="figures") from None
        except ConfigError as exc:
            if source is not None and exc.file is None:
                raise ConfigError(str(exc), file=source) from None
            raise


def load_figures_config(path=None, sets=()) -> FiguresConfig:
    """Read a figures config TOML (defaults when ``path`` is None), then apply ``--set``
    strings (:func:`gradedge.experiments.config.apply_sets`: ``figures.dpi=600``, ``detector.gate=16``)."""
    from gradedge.experiments.config import apply_sets, read_toml

    config = FiguresConfig() if path is None else FiguresConfig.from_dict(read_toml(path), source=str(path))
    if sets:
        config = FiguresConfig.from_dict(apply_sets(config.to_dict(), sets), source="--set")
    return config
