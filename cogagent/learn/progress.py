"""What a bootstrap shows while it runs: a line per episode, per model call and per rule
learned or discarded (with why), and an estimate of the time left: a default-budget
bootstrap on a CPU runs for hours, long silences between lines (benchmarks/RESULTS.md).

`Watch` is what Bootstrap calls (it does nothing); `LineWatch` writes plain lines (a log
file, a pipe); `LiveWatch` adds, on a terminal, a progress bar over the attempt budget and
a live line for the model call in progress (tokens so far and tokens/s where the backend
reports tokens as they come, llama.cpp's does)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from ..terminal import safe


def duration(seconds: float) -> str:
    """`3h05m`, `12m40s`, `45s`: short enough for a status line."""
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


class Watch:
    """The events of a bootstrap; this one ignores them all."""

    def line(self, text: str) -> None:
        """A line of the bootstrap's own (an episode's start and end, the critic)."""

    def begin(self, attempts_left: dict[str, int], max_steps: int) -> None:
        """The run starts: the attempts each family may still run, of max_steps each."""

    def episode(self, family: str, attempt: int, task: str) -> None:
        """An attempt starts."""

    def step(self, llm: bool) -> None:
        """An agent step ended (decided by the model or teacher when `llm`)."""

    def episode_done(self, family: str, attempt: int) -> None:
        """An attempt ended."""

    def family_done(self, family: str) -> None:
        """A family needs no more attempts (its budget left is not spent)."""

    def call_start(self, purpose: str) -> None:
        """A model call starts."""

    def call_tokens(self, n: int) -> None:
        """The call in progress has produced `n` tokens (called as they come)."""

    def call_end(self, purpose: str, completion: Any) -> None:
        """The call ended; `completion` is the backend's Completion (None: none came)."""

    def event(self, kind: str, fields: dict[str, Any]) -> None:
        """A learning event, as logs/events.jsonl records it."""

    def close(self) -> None:
        """The run ended or stopped."""


def event_line(kind: str, f: dict[str, Any]) -> str | None:
    """One line for a learning event: which rule, and why it was kept or not."""
    what = kind.removeprefix("rule_").replace("_", " ")
    if not kind.startswith("rule_") and kind != "critic_failed":
        return None
    if kind == "critic_failed":
        return f"    critic: no usable reply for {f.get('family')}"
    name = f.get("rule_name") or f.get("rule") or f.get("new")
    if isinstance(name, str) and name.startswith("RULE "):
        name = name.split("\n", 1)[0].removeprefix("RULE ")
    english = f.get("english") or ""
    errors = f.get("errors") or []
    why = f.get("detail") or f.get("reason") or (errors[-1] if errors else "")
    if kind == "rule_learned":
        text = f"{name}: {english}" if english else f"{name}"
        if errors:
            text += f" (after {len(errors)} revision{'s' * (len(errors) != 1)})"
        return f"    rule learned: {text}"
    head = f"    rule {what}: {name or english or f.get('action', '')}"
    return head + (f" ({why})" if why else "")


class LineWatch(Watch):
    """Plain lines, one per episode, model call and rule event, and after each attempt
    the time left as measured so far. `write` gets each line."""

    def __init__(self, write: Callable[[str], None], clock: Callable[[], float] = time.monotonic):
        self.write = write
        self.clock = clock
        self.left: dict[str, int] = {}
        self.max_steps = 0
        self.steps_done = 0
        self.step_seconds = 0.0
        self.step_started = 0.0
        self.attempts_done = 0
        self.attempts_total = 0
        self.episode_steps = 0
        self.calls = 0
        self.call_seconds = 0.0
        self.call_purpose = ""
        self.call_started = 0.0
        self.call_tokens_so_far = 0
        self.family = ""

    # -- the budget and the estimate
    def begin(self, attempts_left: dict[str, int], max_steps: int) -> None:
        self.max_steps = max_steps
        self.left = dict(attempts_left)
        self.attempts_total = sum(self.left.values())

    def steps_left(self) -> int:
        """Steps the budget still allows: every attempt left runs to max_steps."""
        return max(sum(self.left.values()) * self.max_steps - self.episode_steps, 0)

    def estimate(self) -> str:
        """The time left at most, from the seconds per step measured so far."""
        if not self.steps_done:
            return "time left: not known until a step has run"
        per_step = self.step_seconds / self.steps_done
        per_call = f", {self.call_seconds / self.calls:.1f} s per model call" \
            if self.calls else ""
        return (f"time left: at most {duration(per_step * self.steps_left())} "
                f"({self.steps_left()} steps of budget at {per_step:.1f} s per step"
                f"{per_call})")

    def short_estimate(self) -> str:
        """The estimate in a few words, for the progress bar."""
        if not self.steps_done:
            return "time left not known yet"
        return f"at most {duration(self.step_seconds / self.steps_done * self.steps_left())} left"

    # -- events
    def line(self, text: str) -> None:
        self.write(text)

    def episode(self, family: str, attempt: int, task: str) -> None:
        self.family = family
        self.episode_steps = 0
        self.step_started = self.clock()

    def step(self, llm: bool) -> None:
        now = self.clock()
        self.steps_done += 1
        self.episode_steps += 1
        self.step_seconds += now - self.step_started
        self.step_started = now

    def episode_done(self, family: str, attempt: int) -> None:
        if self.left.get(family, 0) > 0:
            self.left[family] -= 1
        self.episode_steps = 0
        self.attempts_done += 1
        self.write(f"    {self.estimate()}")

    def family_done(self, family: str) -> None:
        self.left[family] = 0

    def call_start(self, purpose: str) -> None:
        self.call_purpose = purpose
        self.call_started = self.clock()
        self.call_tokens_so_far = 0

    def call_tokens(self, n: int) -> None:
        self.call_tokens_so_far = n

    def call_end(self, purpose: str, completion: Any) -> None:
        seconds = self.clock() - self.call_started
        self.calls += 1
        self.call_seconds += seconds
        if completion is None:
            self.write(f"    model call {purpose}: no reply that keeps the format "
                       f"({duration(seconds)})")
            return
        n = completion.completion_tokens
        model_s = completion.seconds or seconds  # a replay's are the recorded run's
        rate = f", {n / model_s:.1f} tokens/s" if model_s > 0 and n else ""
        self.write(f"    model call {purpose}: {completion.prompt_tokens} prompt + {n} "
                   f"completion tokens in {model_s:.1f} s{rate}")

    def event(self, kind: str, fields: dict[str, Any]) -> None:
        text = event_line(kind, fields)
        if text is not None:
            self.write(safe(text))


class LiveWatch(LineWatch):
    """LineWatch's lines above a live footer on the terminal (rich): a bar over the
    attempt budget with the time left, and the model call in progress."""

    def __init__(self, console: Any = None, clock: Callable[[], float] = time.monotonic):
        from rich.console import Console
        from rich.live import Live

        self.console = console or Console(stderr=True)
        super().__init__(lambda text: self.console.print(text, markup=False,
                                                         highlight=False), clock)
        self.in_call = False
        self.live = Live(self, console=self.console, refresh_per_second=4, transient=True)
        self.live.start()

    def __rich__(self) -> Any:
        from rich.console import Group
        from rich.progress_bar import ProgressBar
        from rich.table import Table
        from rich.text import Text

        done = self.attempts_done
        total = max(done + sum(self.left.values()), 1)
        bar = Table.grid(padding=(0, 1))
        bar.add_row(Text(f"attempt {min(done + 1, total)}/{total}"),
                    ProgressBar(total=total, completed=done, width=30),
                    Text(self.short_estimate()))
        parts: list[Any] = [bar]
        if self.in_call:
            seconds = self.clock() - self.call_started
            n = self.call_tokens_so_far
            rate = f", {n / seconds:.1f} tokens/s" if seconds > 0 and n else ""
            parts.append(Text(f"  model call {self.call_purpose}: {duration(seconds)}"
                              + (f", {n} tokens so far{rate}" if n else ", reading the prompt")))
        return Group(*parts)

    def call_start(self, purpose: str) -> None:
        super().call_start(purpose)
        self.in_call = True

    def call_end(self, purpose: str, completion: Any) -> None:
        self.in_call = False
        super().call_end(purpose, completion)

    def close(self) -> None:
        self.live.stop()


def watch_for(stream: Any, write: Callable[[str], None]) -> LineWatch:
    """A LiveWatch when `stream` is a terminal, else plain lines through `write`."""
    if getattr(stream, "isatty", lambda: False)():
        try:
            return LiveWatch()
        except ImportError:  # rich is a dependency; a stripped install still gets lines
            pass
    return LineWatch(write)
