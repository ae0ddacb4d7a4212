"""``trajrisk evaluate`` of a batch: one JSON line per scenario, on any executor."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ._common import Progress, _bound_names, _fail, _line, _open_executor, _output


def _is_batch(args) -> bool:
    """Several scenarios, a folder, or a batch option: one JSON line per scenario."""
    return (len(args.scenario) > 1 or args.jobs is not None or args.scheduler is not None or args.ordered
            or any(a != "-" and Path(a).is_dir() for a in args.scenario))


def _scenario_files(names: list[str]) -> list[str]:
    """The scenarios of a batch in the order given, a folder standing for its
    .yaml and .yml files by name."""
    files = []
    for name in names:
        p = Path(name)
        if name != "-" and p.is_dir():
            found = sorted(str(q) for q in p.iterdir() if q.suffix in (".yaml", ".yml") and q.is_file())
            if not found:
                raise ValueError(f"{name}: no .yaml or .yml files in this directory")
            files += found
        else:
            files.append(name)
    return files


def _evaluate_unit(options: dict, item: tuple) -> dict:
    """One scenario of a batch (run on a worker): the ``--json`` object with
    ``file`` first and the scenario's warnings before the report's, or
    ``{"file", "error"}`` with its one-line error."""
    name, text, source, error = item
    if error is None:
        from ..report import evaluate
        from ..scenario import read_scenario

        try:
            scenario = read_scenario(text, source=source)
            d = evaluate(scenario, **options).to_dict()
            return {"file": name, **d, "warnings": [*scenario.warnings, *d["warnings"]]}
        except (ValueError, OSError) as e:
            error = _line(e)
        except Exception as e:  # noqa: BLE001 - one file's bug must not stop the batch; its record says what
            error = f"internal error: {e.__class__.__name__}: {_line(e)}"
    return {"file": name, "error": error}


class _JsonLines:
    """JSON lines, each written whole by one write and flushed as it comes:
    a reader (or a killed run) sees whole lines and at most one truncated
    last line. To a file (created or truncated, 0666 minus the umask), or to
    standard output."""

    def __init__(self, path: Path | None):
        import os

        self.fd = None if path is None else os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o666)

    def write(self, record: dict) -> None:
        import os

        line = json.dumps(record) + "\n"
        if self.fd is None:
            sys.stdout.write(line)
            sys.stdout.flush()
            return
        data = line.encode()
        while data:
            data = data[os.write(self.fd, data):]

    def close(self) -> None:
        import os

        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def _cmd_evaluate_batch(args) -> int:
    from functools import partial

    from ..parallel import TaskFailed
    from ..scenario import scenario_text

    if args.csv is not None:
        return _fail("--csv: only with a single scenario (a batch writes one JSON line per scenario)")
    out = None if args.out is None else _output(args.out)
    files = _scenario_files(args.scenario)
    items = []
    for name in files:  # read here: the workers need no access to the files
        try:
            items.append((name, *scenario_text(name), None))
        except ValueError as e:
            items.append((name, None, None, _line(e)))
    options = {"bounds": _bound_names(args.bounds), "samples": args.samples, "rng": args.seed, "tol": args.tol,
               "importance": args.importance, "time": args.time,
               "step_method": args.step_method}
    stack, ex = _open_executor(args)
    sink = _JsonLines(out)
    progress = Progress("evaluate")
    done = failed = 0
    try:
        with stack:
            for k, rec in ex.imap(partial(_evaluate_unit, options), items, ordered=args.ordered, failures="return"):
                if isinstance(rec, TaskFailed):  # a worker died or the result could not come back
                    rec = {"file": items[k][0], "error": f"internal error: {rec.message}"}
                done += 1
                failed += "error" in rec
                sink.write(rec)
                progress(done, len(items), failed=failed)
    finally:
        progress.close()
        sink.close()
    if failed:
        where = f" in {out}" if out is not None else ""
        return _fail(f"{failed} of {len(items)} scenarios failed (the error is in each one's record{where})")
    return 0
