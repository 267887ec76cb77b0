"""`nova ablate …`: the seed paper's ablations measured on NOVA (issue 20, docs/paper.md). Today: ``depth``
(:mod:`nova.paper.ablate_depth`) and ``cbf`` (:mod:`nova.paper.ablate_cbf`); ``zoom`` and ``completion`` add their
subcommands here."""

from __future__ import annotations

import argparse

__all__ = ["add_parser"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    from nova.paper import ablate_cbf, ablate_depth

    p = subparsers.add_parser("ablate", help="the seed paper's ablations on NOVA (docs/paper.md)",
                              description="The seed paper's ablations measured on NOVA (docs/paper.md).")
    sub = p.add_subparsers(dest="ablation", required=True, metavar="ABLATION")
    ablate_depth.add_parser(sub)
    ablate_cbf.add_parser(sub)
    return p
