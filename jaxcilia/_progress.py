"""What a command says while it runs: progress bars, warnings and the files it wrote.

Every long step of the CLI uses `bar` (a tqdm bar on stderr), so every bar looks the same and
obeys one switch: shown on a terminal, hidden when stderr is a file or pipe, and forced on or
off with `JAXCILIA_PROGRESS=1|0`. Only the writing process of a multi-process run draws one.
`warn` and `wrote` are the command's one-line messages: warnings on stderr, and the final
`wrote ...` lines (what a command produced) on stdout.

    with bar(len(files), "analyze", unit="trace") as b:
        for f in files:
            ...
            b.update(1)
    simulate_tip(..., progress=counter(n, "langevin", unit="sample"))   # callback(done)
"""

import contextlib
import os
import sys

ENV = "JAXCILIA_PROGRESS"


def _disable() -> bool | None:
    """tqdm's `disable`: None (shown on a terminal only), or forced by `JAXCILIA_PROGRESS`."""
    flag = os.environ.get(ENV, "").strip().lower()
    if flag in ("0", "no", "false", "off"):
        return True
    if "jax" in sys.modules:  # only the writer of a multi-process run (which needs JAX) draws
        from . import sharding

        if not sharding.is_writer():
            return True
    if flag in ("1", "yes", "true", "on"):
        return False
    return None


@contextlib.contextmanager
def bar(total: int | None, label: str, unit: str = "step", enabled: bool = True):
    """A progress bar on stderr (`tqdm`), `label: 3/10 unit`; yields it (`.update(n)`, `.set_postfix_str`)."""
    from tqdm.auto import tqdm

    with tqdm(total=total, desc=label, unit=unit, file=sys.stderr, leave=False, dynamic_ncols=True,
              disable=True if not enabled else _disable()) as b:
        yield b


def counter(total: int, label: str, unit: str = "step"):
    """A bar driven by a callback `update(done)` (the count so far); it closes itself at `total`."""
    from tqdm.auto import tqdm

    b = tqdm(total=total, desc=label, unit=unit, file=sys.stderr, leave=False, dynamic_ncols=True, disable=_disable())

    def update(done):
        b.update(int(done) - b.n)
        if done >= total:
            b.close()

    return update


def iterate(items, label: str, unit: str = "item", enabled: bool = True):
    """`items`, drawn as a bar while iterated (its length is the total)."""
    from tqdm.auto import tqdm

    return tqdm(items, desc=label, unit=unit, file=sys.stderr, leave=False, dynamic_ncols=True,
                disable=True if not enabled else _disable())


def warn(text: str) -> None:
    """`jaxcilia: warning: TEXT` on stderr (one line)."""
    print(f"jaxcilia: warning: {text}", file=sys.stderr, flush=True)


def wrote(text: str) -> None:
    """The final `wrote PATH (...)` line of a command, on stdout."""
    print(f"wrote {text}", flush=True)
