"""Run directories, atomic output files and provenance (resolved config, seed, versions, commit).

Every file a command writes goes through `atomic_write` (a temporary file renamed into place, with
the user's umask); every directory a command creates under runs/ gets its name through one guard
(`check_name` for names the user gives, `default_name` for names made from data); outputs that are
made once (eval, sweep, report, imports) are built in a `StagedOutput` and renamed into place at the
end; a training run's checkpoint directory is replaced as a unit (`replace_dir`, `recover_dir`).
"""

from __future__ import annotations

import datetime as _dt
import glob
import hashlib
import io
import os
import platform
import re
import secrets
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from sicontrol.inputs import InputError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

PACKAGES = ("sicontrol", "numpy", "pandas", "pyarrow", "pydantic", "gymnasium", "stable-baselines3",
            "torch", "matplotlib", "typer", "rich", "pyyaml")


# -- atomic files ------------------------------------------------------------------------------
def _output_error(exc: OSError, path: Path, what: str) -> InputError:
    return InputError(f"cannot {what}: {exc.strerror or exc}", file=path)


def _fsync_dir(path: Path) -> None:
    """Make a rename in `path` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _new_temp_file(path: Path) -> Path:
    """An empty hidden file beside `path`, created with the user's umask (mkstemp would give 0600)."""
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {path}")


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """Write through a temporary file in the same folder, flushed to disk, then renamed over `path`:
    a reader (or a process killed meanwhile) sees the old file or the new one, never a part.
    A folder that cannot be written is an InputError naming it."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = _new_temp_file(path)
    except OSError as exc:
        raise _output_error(exc, path, "write") from None
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and (exc.filename is None or
                                         os.fsdecode(exc.filename) in (str(tmp), str(path))):
            raise _output_error(exc, path, "write") from None
        raise
    _fsync_dir(path.parent)
    return path


def write_bytes(path: Path, data: bytes) -> Path:
    return atomic_write(path, lambda p: p.write_bytes(data))


def write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def write_yaml(path: Path, data: Any) -> Path:
    return write_text(path, yaml.safe_dump(data, sort_keys=False, allow_unicode=True))


def write_csv(path: Path, df: pd.DataFrame) -> Path:
    return atomic_write(path, lambda p: df.to_csv(p, index=False, lineterminator="\n"))


def write_parquet(path: Path, df: pd.DataFrame, compression_level: int = 3,
                  split_floats: bool = False) -> Path:
    """zstd parquet, atomically. `split_floats`: byte-stream-split encoding for float columns (no
    dictionary), which lets zstd find the repeats in smooth float series: for datasets to ship."""
    options: dict[str, Any] = {}
    if split_floats:
        floats = [c for c in df.columns if df[c].dtype.kind == "f"]
        options = {"use_byte_stream_split": floats,
                   "use_dictionary": [c for c in df.columns if c not in floats]}
    return atomic_write(path, lambda p: df.to_parquet(p, index=False, compression="zstd",
                                                      compression_level=compression_level, **options))


def save_figure(path: Path, fig: Any, dpi: int = 110) -> Path:
    def write(p: Path) -> None:
        buf = io.BytesIO()
        fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight")
        p.write_bytes(buf.getvalue())
    return atomic_write(path, write)


def remove_stale_temp_files(folder: Path) -> list[Path]:
    """Remove the temporary files `atomic_write` leaves when its process is killed. Only for a
    folder this process owns (a run directory under its lock): elsewhere a file may be in use."""
    stale = [p for p in Path(folder).glob(".*.tmp") if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


def file_record(path: Path) -> dict[str, Any]:
    """Size (bytes) and SHA-256 of a file, for a manifest."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return {"bytes": size, "sha256": h.hexdigest()}


def verify_files(folder: Path, records: dict[str, dict[str, Any]], manifest: Path) -> None:
    """Every file a manifest names exists with its recorded size and SHA-256; else InputError
    naming the file and what differs."""
    for name, rec in records.items():
        path = Path(folder) / name
        if not path.is_file():
            raise InputError(f"missing (named by {manifest})", file=path)
        size = path.stat().st_size
        if size != rec["bytes"]:
            raise InputError(f"{size} bytes where {manifest} recorded {rec['bytes']} "
                             "(truncated or changed)", file=path)
        if file_record(path)["sha256"] != rec["sha256"]:
            raise InputError(f"content differs from the SHA-256 in {manifest} (corrupt or changed)",
                             file=path)


# -- names: one guard for every directory a command creates under runs/ --------------------------
_NAME_CHARS = r"\w.+=@,-"
_SAFE_NAME = re.compile(rf"\w[{_NAME_CHARS}]*")
MAX_NAME_LENGTH = 128


def check_name(name: str, field: str, file: str | Path | None = None,
               line: int | None = None) -> str:
    """A run, grid or output name: one path component of letters, digits and . _ - + = @ , that
    does not start with '.' or '-' (so never '..', never a path, never absolute)."""
    if not name:
        raise InputError("must not be empty", file=file, field=field, line=line)
    if len(name) > MAX_NAME_LENGTH:
        raise InputError(f"longer than {MAX_NAME_LENGTH} characters", file=file, field=field,
                         line=line)
    if not _SAFE_NAME.fullmatch(name):
        raise InputError(f"{name!r} is not a plain name: use letters, digits and . _ - + = @ , "
                         "(no '/', no leading '.' or '-')", file=file, field=field, line=line)
    return name


def default_name(*parts: object) -> str:
    """A default directory name from parts that may come from user data (a scenario's `name`):
    characters that are not allowed in a name become '_'. The result passes `check_name`."""
    text = "-".join(str(p) for p in parts if p is not None and str(p) != "")
    text = re.sub(rf"[^{_NAME_CHARS}]", "_", text).lstrip(".-+=@,") or "run"
    return text[:MAX_NAME_LENGTH]


def named_dir(parent: Path, name: str, field: str) -> Path:
    """`parent/name` for a user-given name, refused unless it is a single safe component."""
    return Path(parent) / check_name(name, field)


def timestamp() -> str:
    return _dt.datetime.now().strftime("%Y%m%d-%H%M%S")


def _mkdir(path: Path, **kwargs: Any) -> None:
    try:
        path.mkdir(**kwargs)
    except FileExistsError as exc:
        if kwargs.get("exist_ok"):  # a file where a directory should be
            raise InputError("exists and is not a directory", file=exc.filename or path) from None
        raise
    except OSError as exc:
        raise _output_error(exc, path, "create the directory") from None


def _check_new(path: Path) -> None:
    if path.is_symlink() or (path.exists() and (not path.is_dir() or any(path.iterdir()))):
        raise InputError("output directory already exists and is not empty; runs are never "
                         "overwritten (choose another --out)", file=path)


def new_run_dir(path: Path | None, default_parent: Path, default_name: str) -> Path:
    """Create a fresh run directory; an explicit path that exists is refused, never overwritten.
    `default_name` must be a plain name (`check_name`); `name-2`, `name-3`, ... if taken."""
    if path is not None:
        path = Path(path)
        _check_new(path)
        _mkdir(path, parents=True, exist_ok=True)
        return path
    check_name(default_name, "name")
    _mkdir(Path(default_parent), parents=True, exist_ok=True)
    base = Path(default_parent) / default_name
    candidate, i = base, 1
    while True:
        try:
            _mkdir(candidate)
            return candidate
        except FileExistsError:
            i += 1
            candidate = base.with_name(f"{base.name}-{i}")


# -- directory locks and staged output directories -----------------------------------------------
def _try_lock(path: Path) -> int | None:
    """An open descriptor of directory `path` holding an exclusive flock, or None if another
    process holds it. The lock dies with its process (kill -9 included)."""
    fd = os.open(path, os.O_RDONLY)
    if fcntl is None:  # no flock (Windows): nothing is ever found stale, nothing refused
        return fd
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return fd
    except OSError:
        os.close(fd)
        return None


@contextmanager
def locked_dir(path: Path, what: str = "run") -> Iterator[Path]:
    """Hold an exclusive lock on directory `path` for the block; InputError if another process
    (a second `--resume`, a grid worker) holds it."""
    fd = _try_lock(Path(path))
    if fd is None:
        raise InputError(f"another sictl process is using this {what}; wait for it to end",
                         file=path)
    try:
        yield Path(path)
    finally:
        os.close(fd)


STALE_AFTER_S = 10.0  # a side directory younger than this may be one whose owner has not locked it yet


def _side_dirs(target: Path, kind: str) -> list[Path]:
    return sorted(target.parent.glob(f".{glob.escape(target.name)}.{kind}-*"))


def _new_side_dir(target: Path, kind: str) -> Path:
    """A hidden directory beside `target` (`.NAME.KIND-xxxxxxxx`), with the user's umask."""
    for _ in range(100):
        side = target.parent / f".{target.name}.{kind}-{secrets.token_hex(4)}"
        try:
            os.mkdir(side, 0o777)
            return side
        except FileExistsError:
            continue
        except OSError as exc:
            raise _output_error(exc, target, "create the directory") from None
    raise InputError("no free temporary name", file=target)


def remove_stale_staging(parent: Path) -> list[Path]:
    """Remove the staging directories (`.NAME.partial-*`) of commands that were killed: those whose
    lock no process holds any more."""
    removed = []
    for side in Path(parent).glob(".*.partial-*"):
        try:
            if time.time() - side.stat().st_mtime < STALE_AFTER_S or fcntl is None:
                continue
            fd = _try_lock(side)
        except OSError:
            continue
        if fd is not None:
            try:
                shutil.rmtree(side, ignore_errors=True)
                removed.append(side)
            finally:
                os.close(fd)
    return removed


# For the tests: with this set to "1", a command whose work succeeded kills itself (SIGKILL) right
# before its staged output is renamed into place, where a crash would leave the most behind.
KILL_BEFORE_COMMIT_ENV = "SICONTROL_TEST_KILL_BEFORE_COMMIT"


class StagedOutput:
    """A new output directory built in a hidden staging directory beside it and renamed into place
    only when the whole command succeeded: a failed or killed command leaves no half-written
    output, and the name stays free.

        with StagedOutput(out, RUNS_DIR, default_name("eval", s.name, timestamp())) as stage:
            evaluate(..., stage.work)
        print(stage.path)

    `stage.work` is `.NAME.partial-xxxxxxxx/NAME` beside the target, so it already has the
    target's name. An explicit `path` must not exist (or be an empty directory), checked before any
    work; without one the output goes to `default_parent/default_name` (`-2`, `-3`, ... if taken).
    Staging directories of killed commands are removed the next time one is made in the same
    folder; parent folders the command created are removed again if it fails.
    """

    def __init__(self, path: Path | None, default_parent: Path, default_name: str):
        self.explicit = Path(path) if path is not None else None
        if self.explicit is None:
            check_name(default_name, "name")
        self.target = self.explicit if self.explicit is not None else \
            Path(default_parent) / default_name
        self.work: Path | None = None
        self.path: Path | None = None
        self._staging: Path | None = None
        self._fd: int | None = None
        self._made: list[Path] = []

    def __enter__(self) -> StagedOutput:
        if self.explicit is not None:
            _check_new(self.explicit)
        parent = self.target.parent
        self._made = [a for a in (parent, *parent.parents) if not a.exists()]
        _mkdir(parent, parents=True, exist_ok=True)
        remove_stale_staging(parent)
        self._staging = _new_side_dir(self.target, "partial")
        self._fd = _try_lock(self._staging)
        self.work = self._staging / self.target.name
        _mkdir(self.work)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                if os.environ.get(KILL_BEFORE_COMMIT_ENV) == "1":
                    os.kill(os.getpid(), signal.SIGKILL)
                self.path = self._commit()
        finally:
            if self._staging is not None:
                shutil.rmtree(self._staging, ignore_errors=True)
            if self.path is None:
                for folder in self._made:  # deepest first: the parents this command created
                    try:
                        folder.rmdir()
                    except OSError:
                        break
            if self._fd is not None:
                os.close(self._fd)

    def _commit(self) -> Path:
        assert self.work is not None
        if self.explicit is not None:
            try:
                os.rename(self.work, self.explicit)  # replaces only an empty directory
            except OSError:
                raise InputError("output directory appeared while the command ran; results not "
                                 "written (choose another --out)", file=self.explicit) from None
            _fsync_dir(self.explicit.parent)
            return self.explicit
        candidate, i = self.target, 1
        while True:
            try:
                os.mkdir(candidate)  # reserve the name, then move the results onto it
            except FileExistsError:
                i += 1
                candidate = self.target.with_name(f"{self.target.name}-{i}")
                continue
            except OSError as exc:
                raise _output_error(exc, candidate, "create the directory") from None
            os.rename(self.work, candidate)
            _fsync_dir(candidate.parent)
            return candidate


def replace_dir(new: Path, target: Path, between: Callable[[], None] | None = None) -> None:
    """Make the complete directory `new` the `target`: the old target is moved aside
    (`.NAME.old-*`), `new` moved in, the old one removed. A process killed between the two renames
    leaves both beside an absent target; `recover_dir` puts the right one back."""
    old = None
    if target.exists():
        old = target.parent / f".{target.name}.old-{secrets.token_hex(4)}"
        os.rename(target, old)
    if between is not None:
        between()
    os.rename(new, target)
    _fsync_dir(target.parent)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def staging_dir(target: Path) -> Path:
    """A fresh hidden directory beside `target` to build its next version in (see `replace_dir`)."""
    return _new_side_dir(target, "new")


def recover_dir(target: Path, complete: Callable[[Path], bool]) -> None:
    """After an interrupted `replace_dir`: if `target` is absent, the newest version that
    `complete` accepts (the new one, else the old one) becomes `target`; every other staged or
    old version is removed. Only for a directory this process owns (under `locked_dir`)."""
    news, olds = _side_dirs(target, "new"), _side_dirs(target, "old")
    if not target.exists():
        for side in [d for d in news if complete(d)] + olds:
            os.rename(side, target)
            _fsync_dir(target.parent)
            break
    for side in news + olds:
        if side.exists():
            shutil.rmtree(side, ignore_errors=True)


def git_commit(start: Path | None = None) -> str | None:
    """The commit of the source checkout (with '+dirty' when it has changes), or None."""
    where = start or Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True,
                             timeout=5)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=where,
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return rev.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo where there is one). Training is deterministic on one
    machine but not across CPUs: BLAS kernels differ by CPU and round differently."""
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return cpu or "unknown CPU"


def package_versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0], "platform": platform.platform(), "cpu": cpu_model()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def provenance(command: list[str] | None = None) -> dict[str, Any]:
    return {"created": _dt.datetime.now().isoformat(timespec="seconds"),
            "command": command if command is not None else sys.argv,
            "git_commit": git_commit(), "versions": package_versions()}
