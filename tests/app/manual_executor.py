"""A thread-pool stand-in for the dashboard tests: jobs finish only when a test says so."""

from collections.abc import Callable
from concurrent.futures import Future
from typing import Any


class ManualExecutor:
    def __init__(self) -> None:
        self.jobs: list[tuple[Future, Callable[..., Any], tuple[Any, ...]]] = []

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        future: Future = Future()
        self.jobs.append((future, fn, args))
        return future

    def waiting(self, fn: Callable[..., Any]) -> list[int]:
        """Indices of the jobs of ``fn`` not finished yet."""
        return [k for k, (fut, f, _) in enumerate(self.jobs) if f is fn and not fut.done()]

    def finish(self, job: int | Callable[..., Any], result: Callable[..., Any] | None = None):
        """Run job number ``job``, or the oldest waiting job of the function ``job``
        (with ``result`` standing in for the function if given); its index."""
        if isinstance(job, int):
            k = job
        else:
            pending = self.waiting(job)
            if not pending:
                raise AssertionError(f"no waiting {job.__name__} job")
            k = pending[0]
        future, fn, args = self.jobs[k]
        future.set_result((result or fn)(*args))
        return k
