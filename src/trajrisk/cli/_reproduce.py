"""``trajrisk reproduce``: the experiments, with checkpoints to resume from."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ._common import Progress, _open_executor


def source_digest(root: Path | None = None) -> str:
    """A hash of the package's source (every ``.py`` and ``.pyx`` file under
    ``root``, default the installed package, by relative path and content):
    a checkout whose code changed gets another digest, though ``__version__``
    stays the same within a release."""
    import hashlib

    root = Path(__file__).resolve().parent.parent if root is None else Path(root)
    h = hashlib.sha256()
    for f in sorted(p for ext in ("*.py", "*.pyx") for p in root.rglob(ext)):
        h.update(f.relative_to(root).as_posix().encode() + b"\0")
        h.update(f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


class CheckpointStore:
    """Results of finished work units, one JSON object per line, appended and
    flushed to disk as each finishes, so that a killed run loses at most the
    unit in progress. The file name carries a hash of the configuration, of
    the package's version and of its source (:func:`source_digest`): a
    different configuration, another release or changed code never resumes
    from another's results."""

    def __init__(self, directory: Path, name: str, config: dict):
        import hashlib

        from .. import __version__

        keyed = {"config": config, "trajrisk": __version__, "source": source_digest()}
        key = hashlib.sha256(json.dumps(keyed, sort_keys=True, default=str).encode()).hexdigest()[:12]
        self.path = Path(directory) / f".{name}-{key}.checkpoint.jsonl"

    def load(self) -> dict:
        """Finished records by index; a truncated last line (killed mid-write) is ignored."""
        done = {}
        if not self.path.exists():
            return done
        for line in self.path.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            done[int(rec["index"])] = rec
        return done

    def append(self, record: dict) -> None:
        import os

        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())


def _cmd_reproduce(args) -> int:
    from ..experiments import experiment
    from ..plotting import write_text

    mod = experiment(args.name)
    if args.noise_scale is not None and args.name != "random-environments":
        raise ValueError("--noise-scale: only for random-environments")
    config = (mod.configure(args.quick, args.seed, args.noise_scale if args.noise_scale is not None else 1.0)
              if args.name == "random-environments" else mod.configure(args.quick, args.seed))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stack, ex = _open_executor(args)
    progress = Progress(args.name)
    try:
        with stack:
            if args.name in ("random-environments", "risk-bounded"):
                # the records are written here, in this process, once each, as their environments finish
                store = CheckpointStore(out, args.name, dict(config.__dict__))
                done = store.load()
                if done:
                    print(f"resuming: {len(done)} of {config.environments} environments already done ({store.path}; "
                          "delete it to compute them again)", file=sys.stderr)
                data = mod.run(config, progress=progress, done=done, on_result=store.append, executor=ex)
            else:
                data = mod.run(config, progress=progress, executor=ex)
    finally:
        progress.close()
    written = mod.render(data, out)
    data_path = out / f"{args.name}.json"
    write_text(data_path, json.dumps(data, indent=1, default=str))
    for p in [*written, data_path]:
        print(f"wrote {p}")
    return 0
