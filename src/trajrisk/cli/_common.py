"""What every command shares: the progress bar, error lines, output paths, argument types, executors."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell's convention


class Progress:
    """A progress bar on stderr for long work (tqdm): drawn only on a terminal
    and only once the work has taken more than ``delay`` seconds.

    Call it as ``progress(done, total)``, or ``progress(done, total,
    failed=k)`` over a batch (the failures are shown beside the count); a new
    ``total`` starts a new bar (the next phase of the work); ``close()`` ends it.
    """

    def __init__(self, label: str, stream=None, delay: float = 1.0):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.delay = delay
        self.bar = None
        self.failed = 0

    def __call__(self, done: int, total: int, failed: int = 0) -> None:
        from tqdm import tqdm

        if self.bar is not None and self.bar.total != total:
            self.close()
        if self.bar is None:
            self.bar = tqdm(total=total, desc=self.label, file=self.stream, delay=self.delay, leave=True,
                            disable=None, dynamic_ncols=True)
            self.failed = 0
        if failed != self.failed:
            self.failed = failed
            self.bar.set_postfix_str(f"{failed} failed", refresh=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _fail(msg: str) -> int:
    print(f"trajrisk: error: {msg}", file=sys.stderr)
    return EXIT_USAGE


def _warn(lines) -> None:
    for line in lines:
        print(f"trajrisk: warning: {line}", file=sys.stderr)


def _output(path: str, flag: str = "--out") -> Path:
    """An output file path, checked before any work: its folder must exist
    (none is created behind the user's back) and it must not be a folder."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{flag}: {p} is a directory (give a file name, e.g. {p / 'out.png'})")
    if not p.parent.is_dir():
        raise ValueError(f"{flag}: no such directory {str(p.parent)!r}")
    return p


def _line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return text[0] if text else e.__class__.__name__


def _bound_names(text: str | None):
    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ValueError("--bounds: give a comma-separated list of bound names")
    if names == ["all"]:
        from ..bounds import BOUNDS

        return list(BOUNDS)
    return names


def _open_executor(args):
    """The executor that ``--jobs``/``--scheduler`` ask for, entered on an
    ExitStack (closing it shuts the workers down); Dask's absence or an
    unreachable scheduler is a usage error naming the option."""
    from contextlib import ExitStack

    from ..parallel import DaskUnavailable, executor

    stack = ExitStack()
    try:
        ex = stack.enter_context(executor(args.jobs or 1, args.scheduler))
    except DaskUnavailable as e:
        flag = f"--scheduler {args.scheduler}" if args.scheduler is not None else f"--jobs {args.jobs}"
        raise ValueError(f"{flag}: {e}") from None
    return stack, ex


def _nonneg_int(text: str) -> int:
    """A non-negative integer; an integral float literal such as 1e5 counts."""
    try:
        v = float(text) if any(c in text for c in ".eE") else int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if v < 0 or not float(v).is_integer() or v > 2**62:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return int(v)


def _positive_int(text: str) -> int:
    try:
        v = _nonneg_int(text)
    except argparse.ArgumentTypeError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _float_where(text: str, ok, what: str) -> float:
    """A float for which ``ok`` holds, else argparse's error naming ``what``."""
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not ok(v):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return v


def _positive_float(text: str) -> float:
    return _float_where(text, lambda v: v > 0, "a positive number")


def _level(text: str) -> float:
    return _float_where(text, lambda v: 0 < v < 1, "a level in (0, 1)")


def _point(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y, got {text!r}") from None
    if len(vals) < 2:
        raise argparse.ArgumentTypeError(f"expected X,Y, got {text!r}")
    return vals
