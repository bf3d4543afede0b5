"""Atomic output files: write to a temporary file in the same folder, then rename, so a
crash or Ctrl-C never leaves a half-written report, plot or recording behind."""

import contextlib
import json
import os
import pathlib
import tempfile


def _new_file_mode() -> int:
    """0666 less the process umask, as open() would give (mkstemp alone gives 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextlib.contextmanager
def atomic_writer(path, *, binary=False):
    """Yields a stream to a temporary file that replaces `path` when the block succeeds.

    The folder is created if needed; on any error the temporary file is removed and `path`
    is left as it was.
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8"})) as f:
            yield f
        os.chmod(tmp, _new_file_mode())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text_atomic(path, text: str) -> pathlib.Path:
    with atomic_writer(path) as f:
        f.write(text)
    return pathlib.Path(path)


def write_json_atomic(path, data) -> pathlib.Path:
    return write_text_atomic(path, json.dumps(data, indent=1, allow_nan=False) + "\n")
