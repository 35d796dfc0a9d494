"""Progress of long steps: a bar on a terminal, one short line per step otherwise.

Base layer. Long steps (fitting the classes, calibrating the posteriors, all-pairs
correspondence, cross-validation folds) report through :func:`progress_bar`: with
``progress=True`` a tqdm bar when stderr is a terminal, and otherwise a line when the step
starts and one when it ends (a log file or CI output should not fill with carriage returns);
with ``progress=False`` nothing.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["progress_bar", "step"]


def _plural(unit: str, n: int) -> str:
    if n == 1:
        return unit
    return unit + ("es" if unit.endswith(("s", "ch", "sh", "x")) else "s")


class _Lines:
    """The tqdm interface used here, as two lines on stderr."""

    def __init__(self, total: int | None, desc: str, unit: str) -> None:
        self.total, self.desc, self.unit = total, desc, unit
        self.t0 = time.perf_counter()
        n = "" if total is None else f" {total} {_plural(unit, total)}"
        print(f"shapegrasp: {desc}{n} ...", file=sys.stderr, flush=True)

    def update(self, n: int = 1) -> None:
        """Count `n` units done (nothing is printed until the end)."""

    def close(self) -> None:
        """Print the closing line with the seconds taken."""
        dt = time.perf_counter() - self.t0
        print(f"shapegrasp: {self.desc} done in {dt:.1f} s", file=sys.stderr, flush=True)

    def stop(self, exc: BaseException) -> None:
        """Print the closing line of a step that did not finish (it said "done")."""
        dt = time.perf_counter() - self.t0
        why = "interrupted" if isinstance(exc, KeyboardInterrupt) else "stopped by an error"
        print(f"shapegrasp: {self.desc} {why} after {dt:.1f} s", file=sys.stderr, flush=True)


@contextmanager
def progress_bar(
    progress: bool, *, total: int | None, desc: str, unit: str = "it"
) -> Iterator[Any]:
    """A context giving an object with ``update(n)``: a bar, two lines, or silence.

    Parameters
    ----------
    progress : bool
        Report at all.
    total : int, optional
        Units of work (None: unknown).
    desc : str
        What the step does ("fit", "calibrate").
    unit : str
        The unit counted ("class", "pair").
    """
    if not progress:

        class _Quiet:
            def update(self, n: int = 1) -> None:
                pass

        yield _Quiet()
        return
    if sys.stderr.isatty():
        from tqdm.auto import tqdm

        with tqdm(total=total, desc=desc, unit=unit, leave=False) as bar:
            yield bar
        return
    lines = _Lines(total, desc, unit)
    try:
        yield lines
    except BaseException as exc:
        lines.stop(exc)
        raise
    lines.close()


@contextmanager
def step(progress: bool, desc: str) -> Iterator[None]:
    """One step without units: a line at its start and its end when `progress`."""
    with progress_bar(progress, total=None, desc=desc, unit="step"):
        yield
