"""Mission campaigns: seeded suites of random missions flown in closed loop, with statistics.

    camp = load_campaign("examples/campaign_mixed.toml")
    records = run_campaign(config, tables, "examples/campaign_mixed.toml", seed=0, runs=200)
    stats = summarize(records)

The CLI is ``asmpc-run CONFIG --scenario CAMPAIGN.toml --monte-carlo N --seed K``.
"""

from asmpc.campaign.dubins import dubins_length
from asmpc.campaign.generate import make_run, mission_problems
from asmpc.campaign.runner import fly_run, run_campaign, summarize
from asmpc.campaign.spec import Campaign, Kind, ObstacleSpec, load_campaign

__all__ = ["Campaign", "Kind", "ObstacleSpec", "dubins_length", "fly_run", "load_campaign", "make_run",
           "mission_problems", "run_campaign", "summarize"]
