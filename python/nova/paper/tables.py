"""NOVA's figures beside the seed paper's: flying the runs, the per-column summary over seeds, Markdown and JSON.

A table is a set of rows (a mission, or a trial of a course), each flown on one or more seeds; for each of the
paper's columns (:class:`nova.paper.data.Column`) the row's NOVA cell is the median and the range (min–max) of the
column's metrics.json field over the seeds, printed above the paper's value.
"""

from __future__ import annotations

import math
import statistics
import sys
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence

from nova.paper.data import Column

__all__ = ["Run", "cell", "fly", "markdown_table", "parse_seeds", "summarise"]


def parse_seeds(text: str) -> List[int]:
    """``"0,1,2"`` or ``"0-3"`` (or a mix, ``"0-2,7"``) → the seeds in the order given, each once."""
    seeds: List[int] = []
    for part in str(text).split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            values = list(range(int(lo), int(hi) + 1)) if sep else [int(part)]
        except ValueError:
            raise ValueError(f"--seeds takes integers ≥ 0 separated by commas, or ranges A-B (e.g. 0,1,2 or 0-3), "
                             f"got {text!r}") from None
        if sep and int(hi) < int(lo):
            raise ValueError(f"--seeds range {part!r} is empty: write A-B with A ≤ B")
        seeds += [s for s in values if s not in seeds]
    if any(s < 0 for s in seeds):
        raise ValueError(f"--seeds must be ≥ 0, got {text!r}")
    if not seeds:
        raise ValueError(f"--seeds names no seed: {text!r}")
    return seeds


class Run:
    """The options every flight of a table shares: the simulator's mode, the duration, the stack's configuration
    and where the run outputs go."""

    def __init__(self, fast: bool, duration_s: Optional[float], config: Any = None, out: Optional[Path] = None,
                 plots: bool = False, progress: bool = True) -> None:
        if duration_s is not None and not (isinstance(duration_s, (int, float)) and duration_s > 0):
            raise ValueError(f"--duration must be > 0 s, got {duration_s}")
        if plots and out is None:
            raise ValueError("--plots writes PNG files into --out DIR: give --out")
        self.fast, self.duration_s, self.config, self.out, self.plots, self.progress = (
            bool(fast), duration_s, config, out, bool(plots), bool(progress))
        if self.render_rgb and self.fast:
            raise ValueError("--fast renders no RGB image, which a neural detector needs: fly rendered (drop --fast) "
                             "or configure perception.detector.backend: simulated")

    @property
    def render_rgb(self) -> bool:
        """Whether the world must draw RGB: only for a configured network detector (``perception.detector.backend``,
        where the configuration has it), as ``nova sim`` does; the simulated detector reads the segmentation."""
        backend = getattr(getattr(getattr(self.config, "perception", None), "detector", None), "backend", "simulated")
        return backend != "simulated"


def fly(world: Any, config: Any, seed: int, run: Run, label: str, out_dir: Optional[Path]) -> Dict[str, Any]:
    """One mission as ``nova sim`` flies it (the same runner, simulator settings and flight recorder) → its
    metrics.json dictionary; with ``out_dir`` the run's metrics.json, table.md, profile.json (and plots, and a
    post-mortem after a collision) are written there."""
    from nova.sim.config import SimConfig
    from nova.sim.postmortem import FlightRecorder, write_postmortem
    from nova.sim.runner import run_mission

    sim = SimConfig(render=not run.fast)
    result = run_mission(world, seed=seed, duration_s=run.duration_s, config=config, sim=sim,
                         recorder=FlightRecorder())
    if out_dir is not None:
        result.write(out_dir, plots=run.plots)
        for line in write_postmortem(result.recording, out_dir, plots=run.plots):
            print(f"{label}: {line}", file=sys.stderr)
    m = result.metrics
    if run.progress:
        print(f"{label}: {m['sim_seconds']:.1f} s simulated in {m['wall_seconds']:.1f} s", file=sys.stderr)
    return m


def _finite(values: Sequence[float]) -> List[float]:
    return [v for v in values if isinstance(v, (int, float)) and math.isfinite(v)]


def summarise(runs: Mapping[str, Mapping[int, Mapping[str, float]]], columns: Sequence[Column],
              paper: Mapping[str, Mapping[str, float]]) -> Dict[str, Any]:
    """{row: {"nova": {column key: {"median", "min", "max", "values"}}, "paper": {column key: value}}} from
    ``runs`` = {row: {seed: metrics}}; a NaN value (nothing measured, e.g. no lock in a short run) is listed in
    "values" as None and left out of the median and range."""
    out: Dict[str, Any] = {}
    for row, by_seed in runs.items():
        nova: Dict[str, Any] = {}
        for c in columns:
            vals = [float(m[c.field]) * c.scale for m in by_seed.values()]
            fin = _finite(vals)
            nova[c.key] = {"median": statistics.median(fin) if fin else None, "min": min(fin) if fin else None,
                           "max": max(fin) if fin else None,
                           "values": [v if math.isfinite(v) else None for v in vals]}
        out[row] = {"seeds": list(by_seed), "nova": nova, "paper": dict(paper.get(row, {}))}
    return out


def cell(stat: Mapping[str, Any], digits: int) -> str:
    """A NOVA cell: the median, and the range over the seeds when they differ (``10.3 (10.2–10.4)``)."""
    if stat["median"] is None:
        return "–"
    text = f"{stat['median']:.{digits}f}"
    lo, hi = f"{stat['min']:.{digits}f}", f"{stat['max']:.{digits}f}"
    if lo != hi:
        text += f" ({lo}–{hi})"
    if any(v is None for v in stat["values"]):
        text += f" [{sum(v is None for v in stat['values'])} n/a]"
    return text


def markdown_table(summary: Mapping[str, Any], columns: Sequence[Column], first: Sequence[str],
                   first_cells: Mapping[str, Sequence[str]], paper_label: str, nova_label: str = "") -> str:
    """Two rows per table row: NOVA (median (range) over the seeds) and the paper's, under the paper's columns.
    ``first``: headers of the leading columns, ``first_cells[row]`` their cells; ``nova_label``: the NOVA row's
    source cell (default: how many seeds it summarises)."""
    head = "| " + " | ".join(list(first) + ["source"] + [c.header for c in columns]) + " |"
    sep = "|" + "---|" * (len(first) + 1) + "---:|" * len(columns)
    lines = [head, sep]
    for row, s in summary.items():
        n = len(s["seeds"])
        who = nova_label or (f"NOVA, median (range) of {n} seeds" if n > 1 else "NOVA, 1 seed")
        lines.append("| " + " | ".join(list(first_cells[row]) + [who]
                                       + [cell(s["nova"][c.key], c.nova_digits) for c in columns]) + " |")
        ref = s["paper"]
        lines.append("| " + " | ".join([""] * len(first) + [paper_label]
                                       + [f"{ref[c.key]:.{c.digits}f}" if c.key in ref else "—" for c in columns])
                     + " |")
    return "\n".join(lines) + "\n"


def plot_beside(summary: Mapping[str, Any], columns: Sequence[Column], path: Path, title: str,
                nova_label: str = "NOVA (median, range)") -> None:
    """One panel per column: NOVA's median (dot) and range (bar) per row, the paper's value (cross) beside."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(columns)
    ncols = min(5, n)
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 2.9 * nrows), squeeze=False)
    rows = list(summary)
    x = list(range(len(rows)))
    for ax, c in zip(axes.ravel(), columns):
        for i, row in enumerate(rows):
            st = summary[row]["nova"][c.key]
            if st["median"] is not None:
                ax.errorbar([i - 0.1], [st["median"]], yerr=[[st["median"] - st["min"]], [st["max"] - st["median"]]],
                            fmt="o", color="tab:blue", capsize=3, label=nova_label if i == 0 else None)
            if c.key in summary[row]["paper"]:
                ax.plot([i + 0.1], [summary[row]["paper"][c.key]], "x", color="tab:red", markersize=8,
                        label="paper" if i == 0 else None)
        ax.set_title(c.header, fontsize=9)
        ax.set_xticks(x)
        ax.set_xticklabels(rows, rotation=30, ha="right", fontsize=7)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
