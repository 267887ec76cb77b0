"""The seed paper's tables reproduced on NOVA, side by side (issue 20): the paper's numbers as data
(:mod:`nova.paper.data`) and the commands ``nova paper table1 | table2`` (docs/paper.md)."""

from nova.paper.data import TABLE_I, TABLE_I_COLUMNS, TABLE_II, TABLE_II_COLUMNS

__all__ = ["TABLE_I", "TABLE_I_COLUMNS", "TABLE_II", "TABLE_II_COLUMNS"]
