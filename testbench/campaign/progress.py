"""Progress of a campaign's cells on stderr, readable where it is read.

On a terminal: one tqdm bar per cell (samples simulated), redrawn in place. Anywhere else (a
log file, ``fxbench run > run.log 2>&1``, CI): no cursor codes, one plain line per finished
cell, e.g. ``[3/12] jturn__noise: done in 4.2 s``.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

__all__ = ["CellProgress"]


class CellProgress:
    """What the campaign reports while its cells run.

    Parameters
    ----------
    totals : dict
        Cell id -> samples the cell simulates, in display order.
    done : set of str
        Cells finished in an earlier run (``--resume``): shown as done, not reported again.
    enabled : bool
        False: nothing is written.
    stream : file, optional
        Where to write (default ``sys.stderr``); bars only if it is a terminal.
    """

    def __init__(self, totals: dict[str, int], done: set[str], enabled: bool, stream: TextIO | None = None) -> None:
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.bars: dict[str, Any] = {}
        self.count = len(totals)
        self.finished = len(set(done) & set(totals))
        self.started: dict[str, float] = {}
        isatty = getattr(self.stream, "isatty", None)
        self.terminal = bool(enabled and isatty is not None and isatty())
        if not self.terminal:
            return
        from tqdm import tqdm

        width = max((len(c) for c in totals), default=0)
        for pos, (cid, total) in enumerate(totals.items()):
            bar = tqdm(
                total=total,
                desc=cid.ljust(width),
                position=pos,
                file=self.stream,
                unit="smp",
                unit_scale=True,
                leave=True,
                dynamic_ncols=True,
                bar_format="{desc} {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} {postfix}",
            )
            if cid in done:
                bar.n = total
                bar.set_postfix_str("done (earlier run)")
            self.bars[cid] = bar

    def start(self, cid: str) -> None:
        """Cell ``cid`` was submitted (again, after a worker crash: its bar restarts)."""
        self.started[cid] = time.monotonic()
        if self.terminal:
            self.bars[cid].reset()
            self.bars[cid].set_postfix_str("running")

    def update(self, cid: str, n: int) -> None:
        """``n`` more samples of cell ``cid`` were simulated."""
        if self.terminal and cid in self.bars:
            self.bars[cid].update(n)

    def finish(self, cid: str, state: str) -> None:
        """Cell ``cid`` ended in ``state`` (``"done"``, ``"failed"``)."""
        if not self.enabled:
            return
        self.finished += 1
        if self.terminal:
            bar = self.bars[cid]
            if state == "done":
                bar.n = bar.total
            bar.set_postfix_str(state)
            bar.refresh()
            return
        t0 = self.started.get(cid)
        took = f" in {time.monotonic() - t0:.1f} s" if t0 is not None else ""
        print(f"[{self.finished}/{self.count}] {cid}: {state}{took}", file=self.stream, flush=True)

    def close(self) -> None:
        """Release the bars (the last state of each stays on the terminal)."""
        for bar in self.bars.values():
            bar.close()
        self.bars = {}
