"""How the figure scripts of this directory write their PNGs: the project's output rule, once.

The rule is the one ``ecc-sim`` and ``ecc-controller`` follow for their own files (README,
"Output paths"): a new name or a regular file is written atomically (a temporary file in the same
directory, renamed over it, so an interrupted run leaves the old figure or none, never half of
one); a character device or FIFO is written through, never replaced; a directory where a PNG
should go, anything else that is not a regular file, or an output directory that is not a
directory is refused before any work starts, with one ``error:`` line and exit status 2. A new
figure gets the mode a plain ``open()`` would give it (0666 less the umask); a symbolic link to a
figure keeps pointing to it.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path
from typing import NoReturn, Sequence

DPI = 130


def pyplot():
    """matplotlib.pyplot on the headless Agg backend, imported when first needed: a refusal
    does not wait for it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def refuse(msg: str) -> NoReturn:
    """Bad input or a bad output path: one `error:` line, exit status 2 (as ecc-sim's refusals)."""
    print(f"error: {msg}", file=sys.stderr)
    sys.exit(2)


def check_output(path: Path) -> None:
    """Refuses, before any work, a PNG path that could only be destroyed or not written."""
    if path.is_dir():
        refuse(f"output `{path}` is a directory")
    if path.exists() and not (path.is_file() or path.is_char_device() or path.is_fifo()):
        refuse(f"output `{path}` is neither a regular file, a character device nor a FIFO")


def check_out(out: Path, pngs: Sequence[Path]) -> None:
    """Checks the output directory `out` and every PNG path in it (before any work)."""
    if out.exists() and not out.is_dir():
        refuse(f"--out `{out}` exists and is not a directory")
    for png in pngs:
        check_output(png)


def make_out(out: Path) -> None:
    """Creates the output directory `out` (checked by `check_out`), its parents included."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        refuse(f"cannot create --out `{out}`: {e.strerror or e}")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def save(fig, path: Path) -> None:
    """Writes `fig` as PNG at `path` by the output rule (see the module docs) and closes it."""
    if path.exists() and (path.is_char_device() or path.is_fifo()):
        # Renaming over a device would replace it with a regular file.
        with open(path, "wb") as f:
            fig.savefig(f, format="png", dpi=DPI)
    else:
        # A symbolic link to a figure: the figure it points to is replaced, the link stays.
        target = Path(os.path.realpath(path)) if path.is_symlink() and path.is_file() else path
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
        try:
            # mkstemp's file is private (0600); the figure is the user's, as a plain open() makes it.
            os.fchmod(fd, 0o666 & ~_umask())
            with os.fdopen(fd, "wb") as f:
                fig.savefig(f, format="png", dpi=DPI)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, target)
        except BaseException:
            # Ctrl-C included: the temporary file goes, the old figure (if any) stays.
            Path(tmp).unlink(missing_ok=True)
            raise
    pyplot().close(fig)
    print(f"wrote {path}")
