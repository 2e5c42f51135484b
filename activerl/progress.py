"""Progress reporting for long runs: a rich bar on a terminal, nothing in tests."""

from __future__ import annotations

import contextlib


class NullProgress:
    """Accepts every call and shows nothing."""

    def phase(self, description: str, total: int) -> None: ...

    def advance(self, n: int = 1) -> None: ...

    def status(self, **fields) -> None: ...


class RichProgress:
    """One bar per phase (offline training, epoch e: collect / train / refit / evaluate), with the
    epoch, environment steps and last score in its description."""

    def __init__(self, label: str):
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.label = label
        self._progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                  TimeElapsedColumn(), transient=False)
        self._task = None
        self._fields: dict = {}

    def __enter__(self):
        self._progress.__enter__()
        return self

    def __exit__(self, *exc):
        return self._progress.__exit__(*exc)

    def _description(self, phase: str) -> str:
        extra = " ".join(f"{k}={v}" for k, v in self._fields.items())
        return f"[bold]{self.label}[/] {phase} {extra}"

    def phase(self, description: str, total: int) -> None:
        if self._task is not None:
            self._progress.update(self._task, visible=False)
        self._phase = description
        self._task = self._progress.add_task(self._description(description), total=max(total, 1))

    def advance(self, n: int = 1) -> None:
        if self._task is not None:
            self._progress.advance(self._task, n)

    def status(self, **fields) -> None:
        self._fields.update(fields)
        if self._task is not None:
            self._progress.update(self._task, description=self._description(self._phase))


@contextlib.contextmanager
def progress_for(label: str, enabled: bool):
    if not enabled:
        yield NullProgress()
        return
    with RichProgress(label) as p:
        yield p
