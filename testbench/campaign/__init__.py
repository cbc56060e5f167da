"""Campaigns of MiL runs: configuration, cells, executors, run directories, ``fxbench run``.

    from testbench.campaign import load_config, run_campaign
    cfg = load_config(None, quick=True)            # None -> the paper's campaign
    run_dir = run_campaign(cfg, reports_dir=Path("reports"), jobs=None, scheduler=None,
                           resume=None, progress=True)

See ``docs/runs.md`` for the scenarios, disturbance definitions, tuning procedure, metrics and
the run-directory layout.
"""

from .config import DEFAULT_CONFIG, CampaignConfig, ConfigError, load_config
from .runner import CampaignError, CampaignInterrupted, run_campaign

__all__ = [
    "DEFAULT_CONFIG",
    "CampaignConfig",
    "CampaignError",
    "CampaignInterrupted",
    "ConfigError",
    "load_config",
    "run_campaign",
]
