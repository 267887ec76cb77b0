"""The seed paper's numbers as data, for the side-by-side tables of `nova paper` (issue 20).

Source: NOVA, Saviolo & Loianno, arXiv 2506.18689, as transcribed in ``../shared/PAPER.md``: "Table I — the four
outdoor missions" (one real flight per mission, GPS as ground truth) and "Table II — repeatability, indoor–outdoor
course, d_safe 8 m". Values are copied digit for digit; a test compares them with PAPER.md when it is present.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Tuple

__all__ = ["Column", "PAPER", "TABLE_I", "TABLE_I_COLUMNS", "TABLE_I_SOURCE", "TABLE_II", "TABLE_II_COLUMNS",
           "TABLE_II_SOURCE"]

PAPER = "NOVA, Saviolo & Loianno, arXiv 2506.18689"
TABLE_I_SOURCE = f"{PAPER}, Table I (../shared/PAPER.md, \"Table I — the four outdoor missions\")"
TABLE_II_SOURCE = f"{PAPER}, Table II (../shared/PAPER.md, \"Table II — repeatability, indoor–outdoor course\")"


@dataclass(frozen=True)
class Column:
    """One column of a paper table and the NOVA metrics.json field that measures the same quantity."""

    key: str
    """The column's key in :data:`TABLE_I` / :data:`TABLE_II` rows and in the JSON output."""
    header: str
    """The Markdown header (with units)."""
    field: str
    """The metrics.json field (:data:`nova.sim.metrics.METRIC_FIELDS`)."""
    scale: float = 1.0
    """metrics.json value × scale = the paper's unit (detection rate 0…1 → %)."""
    digits: int = 1
    """Decimals of the paper's value (as printed in the paper)."""
    nova_digits: int = 1
    """Decimals of NOVA's value (more where a goal compares it at that precision, e.g. distance min vs d_safe)."""


TABLE_I_COLUMNS: Tuple[Column, ...] = (
    Column("speed_kmh_mean", "speed mean km/h", "speed_kmh_mean"),
    Column("speed_kmh_max", "speed max km/h", "speed_kmh_max"),
    Column("effort_mps2_mean", "effort mean m/s²", "effort_mps2_mean"),
    Column("effort_mps2_max", "effort max m/s²", "effort_mps2_max"),
    Column("pitch_deg_mean", "pitch mean °", "pitch_deg_mean"),
    Column("pitch_deg_max", "pitch max °", "pitch_deg_max"),
    Column("distance_m_mean", "distance mean m", "distance_m_mean"),
    Column("distance_m_min", "distance min m", "distance_m_min", nova_digits=2),
    Column("d_safe_m", "d_safe m", "d_safe_m"),
    Column("detection_pct", "detections %", "target_detection_rate", scale=100.0),
)
"""Table I's columns, in the paper's order."""

_I_KEYS = tuple(c.key for c in TABLE_I_COLUMNS)


def _row(keys: Tuple[str, ...], *values: float) -> Dict[str, float]:
    assert len(keys) == len(values)
    return dict(zip(keys, values))


TABLE_I: Dict[str, Dict[str, float]] = {
    # mission (NOVA's scenario name): speed mean, max km/h; effort mean, max m/s²; pitch mean, max °; distance mean,
    # min m; d_safe m; detections %
    "urban-maze": _row(_I_KEYS, 5.7, 14.0, 10.2, 32.4, 2.3, 15.0, 8.2, 6.2, 6.0, 98.6),
    "forest-trail": _row(_I_KEYS, 35.0, 53.3, 10.2, 13.9, 10.1, 19.6, 10.0, 8.4, 8.0, 94.5),
    "building-transition": _row(_I_KEYS, 17.6, 37.6, 10.3, 22.6, 5.3, 16.6, 9.9, 8.9, 8.0, 96.2),
    "elevated-tracking": _row(_I_KEYS, 14.5, 27.5, 10.3, 22.8, 7.7, 28.8, 9.4, 8.8, 8.0, 93.1),
}
"""Table I, one real flight per mission, keyed by NOVA's scenario names (Urban Maze, Forest Trail, Building
Transition, Elevated Tracking)."""

TABLE_II_COLUMNS: Tuple[Column, ...] = (
    Column("distance_m_mean", "distance mean m", "distance_m_mean"),
    Column("distance_m_min", "distance min m", "distance_m_min", nova_digits=2),
    Column("rel_speed_mps_mean", "relative velocity mean m/s", "rel_speed_mps_mean", nova_digits=2),
    Column("rel_speed_mps_max", "relative velocity max m/s", "rel_speed_mps_max", nova_digits=2),
)
"""Table II's measured columns (trial and direction are the row's)."""

_II_KEYS = tuple(c.key for c in TABLE_II_COLUMNS)

TABLE_II: Tuple[Tuple[int, str, Dict[str, float]], ...] = (
    (1, "forward", _row(_II_KEYS, 9.9, 8.9, 0.1, 0.5)),
    (2, "forward", _row(_II_KEYS, 9.5, 8.7, 0.2, 0.4)),
    (3, "reverse", _row(_II_KEYS, 9.1, 8.9, 0.1, 0.5)),
    (4, "reverse", _row(_II_KEYS, 9.3, 8.6, 0.2, 0.5)),
)
"""Table II: (trial, direction, values), d_safe 8 m."""
