"""Progress on long work, drawn with rich on standard error: a spinner with the elapsed time
for one step, a bar for counted work (samples of a sweep, levels of a family, an
execution's progress). Silent when standard error is not a terminal or with
--quiet, so pipes and logs only ever get the result.

rich is imported only when something is drawn (`springline --help` stays fast).
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator
from typing import IO, Any


class Reporter:
    """Where a command reports its progress; `enabled` is False when it must stay silent."""

    def __init__(self, quiet: bool = False, stream: IO[str] | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = not quiet and bool(getattr(self.stream, "isatty", lambda: False)())
        self._console: Any = None

    @property
    def console(self) -> Any:
        """The rich Console on the stream (made on first use)."""
        if self._console is None:
            from rich.console import Console

            self._console = Console(file=self.stream)
        return self._console

    @contextlib.contextmanager
    def step(self, text: str, done: str = "") -> Iterator[None]:
        """A spinner with `text` and the elapsed time while the block runs; then one line:
        `done` (with `{seconds}` filled in), or nothing when `done` is empty."""
        if not self.enabled:
            yield
            return
        t0 = time.perf_counter()
        with self.console.status(text, spinner="dots"):
            yield
        if done:
            self.console.print(done.format(seconds=time.perf_counter() - t0))

    @contextlib.contextmanager
    def bar(
        self, text: str, total: float, *, count: str = "", done: str = "", **fields: str
    ) -> Iterator[Any]:
        """A progress bar: the block gets `update(completed, description=..., total=...,
        **fields)` (a no-op when silent). `count` names the unit of work ("samples"): the
        bar then shows `done/total <count>`; `fields` name extra columns shown after it;
        `done` is printed at the end as for `step`. A block that raises leaves no bar."""
        if not self.enabled:
            yield lambda *_a, **_k: None
            return
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TaskProgressColumn,
            TextColumn,
            TimeElapsedColumn,
        )

        counted = [MofNCompleteColumn(), TextColumn(count)] if count else []
        extra = [TextColumn(f"{name} {{task.fields[{name}]}}") for name in fields]
        t0 = time.perf_counter()
        with Progress(
            TextColumn("{task.description}"),
            BarColumn(bar_width=20),
            TaskProgressColumn(),
            *counted,
            *extra,
            TimeElapsedColumn(),
            console=self.console,
        ) as progress:
            task = progress.add_task(text, total=total, **fields)

            def update(completed: float, **values: Any) -> None:
                progress.update(task, completed=completed, **values)

            try:
                yield update
            except BaseException:  # a refusal: its message, not a bar stuck short of the end
                progress.update(task, visible=False)
                raise
        if done:
            self.console.print(done.format(seconds=time.perf_counter() - t0))
