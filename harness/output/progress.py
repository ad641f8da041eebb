"""Progress of a job made of phases (validate: scenario runs, sweeps, figures, checks and claims, report).

On a terminal each phase shows a tqdm bar (count, rate, elapsed time) that stays on screen when the phase ends.
Elsewhere (CI logs, a pipe) each phase prints exactly one line when it ends: "<job>: <phase>: <done>/<total>
<unit> in <seconds> s", or "<job>: <phase> in <seconds> s" for a phase without a count.
"""
from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import IO

from tqdm import tqdm


def progress_bar(**kwargs: object) -> tqdm:
    """A tqdm bar sized to the terminal, or to 80 x 24 where the terminal reports a size of 0 (a pseudo-terminal
    under `script` or `docker run -t`, on which tqdm would otherwise draw nothing)."""
    size = shutil.get_terminal_size()
    return tqdm(ncols=size.columns, nrows=size.lines, **kwargs)


class Phases:
    """Reports phases of a job on `stream` (default stderr); `timings` collects every phase's wall time [s]."""

    def __init__(self, job: str, stream: IO[str] | None = None, terminal: bool | None = None) -> None:
        self.job = job
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.terminal = bool(isatty and isatty()) if terminal is None else terminal
        self.timings: dict[str, float] = {}

    @contextmanager
    def phase(self, name: str, total: int | None = None, unit: str = "",
              detail: str = "") -> Iterator[Callable[[int], None]]:
        """Time one phase (its time goes to timings[name]); yields advance(n=1), to be called as parts of the
        phase finish. `detail` is shown after the name, e.g. "sweeps (4 x 100 drawn plants)"."""
        label = f"{name} ({detail})" if detail else name
        start = time.perf_counter()
        done = 0
        bar = progress_bar(total=total, desc=f"{self.job}: {label}", unit=f" {unit}" if unit else "it",
                           file=self.stream, leave=True) if self.terminal else None

        def advance(n: int = 1) -> None:
            nonlocal done
            done += n
            if bar is not None:
                bar.update(n)

        failed = False
        try:
            yield advance
        except BaseException:
            failed = True
            raise
        finally:
            elapsed = time.perf_counter() - start
            self.timings[name] = elapsed
            if bar is not None:
                bar.close()
            else:
                count = f": {done}/{total}{' ' + unit if unit else ''}" if total is not None else ""
                print(f"{self.job}: {label}{count} {'failed after' if failed else 'in'} {elapsed:.1f} s",
                      file=self.stream, flush=True)
