"""The report's run facts section: what metadata.json records (versions, FMUs, seeds, the
chosen hyperparameters), the cells, the method failures and the configuration as run.
"""

from __future__ import annotations

from ..rundir import RunData
from .failures import failures_table, method_failures
from .svg import esc
from .tables import cells_table, hyperparameter_table, value_html

__all__ = ["facts_section"]

_FACT_KEYS = (
    ("git", "Git"),
    ("git_commit", "Git commit"),
    ("versions", "Versions"),
    ("fmus", "FMUs (names and hashes)"),
    ("seeds", "Seeds"),
    ("hyperparameters", "Hyperparameters"),
    ("tuning", "How hyperparameters were chosen"),
    ("hyperparameter_selection", "How hyperparameters were chosen"),
    ("start_time", "Start time"),
    ("end_time", "End time"),
    ("wall_time_s", "Wall time [s]"),
)


def facts_section(run: RunData) -> str:
    meta = run.metadata
    out = ['<section id="facts"><h2>Run facts</h2>']
    rows = [f"<tr><th>run directory</th><td>{esc(run.name)}</td></tr>"]
    shown = set()
    for key, label in _FACT_KEYS:
        if key not in meta:
            continue
        shown.add(key)
        value = meta[key]
        if key == "tuning" and isinstance(value, dict) and "chosen" in value:
            table = hyperparameter_table(value["chosen"])
            if table is not None:
                rest = {k: v for k, v in value.items() if k != "chosen"}
                rows.append(
                    f"<tr><th>{esc(label)}</th><td>{value_html(rest)}"
                    f"<h4>chosen per identification case</h4>{table}</td></tr>"
                )
                continue
        rows.append(f"<tr><th>{esc(label)}</th><td>{value_html(value)}</td></tr>")
    for key, value in meta.items():
        if key == "config":  # the same as config.toml, shown verbatim below
            rows.append('<tr><th>config</th><td>see <a href="#config-text">the configuration as run</a></td></tr>')
        elif key not in shown:
            rows.append(f"<tr><th>{esc(key)}</th><td>{value_html(value)}</td></tr>")
    out.append(f'<table class="kv" id="facts-table">{"".join(rows)}</table>')
    out.append("<h3>Cells</h3>" + cells_table(run))
    fails = method_failures(run)
    if fails:
        out.append(
            '<h3 id="method-failures">Method failures</h3><p class="note">Methods that '
            "stopped inside a finished cell (the other methods and wheels ran to the "
            "end); the whole message is in the cell's status.json.</p>" + failures_table(fails)
        )
    out.append("<h3>Configuration as run (config.toml)</h3>")
    out.append(f'<pre id="config-text">{esc(run.config_text) or "(no config.toml)"}</pre>')
    out.append("</section>")
    return "".join(out)
