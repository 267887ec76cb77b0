"""Monte-Carlo campaigns of simulated missions (``nova campaign run``) and the faults injected into them."""

from nova.campaigns.faults import FAULTS, parse_faults
from nova.campaigns.runs import RunSpec, parse_seeds, run_campaign, run_one

__all__ = ["FAULTS", "RunSpec", "parse_faults", "parse_seeds", "run_campaign", "run_one"]
