"""The training progress bar (rich, on stderr, as the rest of the CLI), shared by GraphPPO and the
SB3 baselines."""
from __future__ import annotations

from typing import Any


class TrainProgress:
    """Steps done out of `total`, elapsed time and ETA, with a line of figures under the bar;
    nothing when `quiet`."""

    def __init__(self, total: int, label: str, initial: int = 0, quiet: bool = False):
        self.total, self.label, self.initial, self.quiet = total, label, initial, quiet
        self._prog: Any = None
        self._task: Any = None

    def __enter__(self) -> TrainProgress:
        if not self.quiet:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn, TimeRemainingColumn
            from rich.text import Text

            class TwoLines(Progress):
                """The bar on one line, the figures on the next (so that neither is cut at 80 columns)."""

                def get_renderables(self):
                    yield self.make_tasks_table(self.tasks)
                    for task in self.tasks:
                        if task.fields.get("info"):
                            yield Text("  " + task.fields["info"], no_wrap=True, overflow="ellipsis")

            self._prog = TwoLines("[progress.description]{task.description}", BarColumn(bar_width=24),
                                  MofNCompleteColumn(), TimeElapsedColumn(), "eta", TimeRemainingColumn(),
                                  console=Console(stderr=True))
            self._prog.__enter__()
            self._task = self._prog.add_task(self.label, total=self.total, completed=min(self.initial, self.total),
                                             info="")
        return self

    def update(self, steps: int, info: str | None = None) -> None:
        """`steps` done so far (shown at most `total`), and the figures to show under the bar."""
        if self._prog is not None:
            fields = {} if info is None else {"info": info}
            self._prog.update(self._task, completed=min(steps, self.total), **fields)

    def __exit__(self, *exc: Any) -> None:
        if self._prog is not None:
            self._prog.__exit__(*exc)
            self._prog = None

    def sb3_callback(self) -> Any:
        """An SB3 callback that moves this bar at every environment step."""
        from stable_baselines3.common.callbacks import BaseCallback

        progress = self

        class ProgressCallback(BaseCallback):
            def _on_step(self) -> bool:
                progress.update(self.model.num_timesteps)
                return True

        return ProgressCallback()
