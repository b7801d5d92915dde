"""C sources compiled with the system's compiler at first use, cached, and loaded by ctypes.

``build_library(source, flags, error)`` compiles one C file into a shared library and loads
it. The library is cached in ``$TREMORCOSIM_CACHE`` (default ``$XDG_CACHE_HOME/tremor-cosim``,
else ``~/.cache/tremor-cosim``, else the temporary directory), under a name with the hash of
the source and of the compiler command (and, for builds tuned to this processor, of the
processor's identity), so a changed source is rebuilt and concurrent processes never load a
half-written file: each writes its own and renames it into place. The compiler is ``$CC``,
else the first of ``cc``, ``gcc``, ``clang`` on the path.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

SHARED_FLAGS = ("-O3", "-std=c99", "-shared", "-fPIC")
NATIVE_FLAG = "-march=native"   # a build for this processor's instruction set


def cache_dir() -> Path:
    """Where the compiled libraries are kept (module docstring)."""
    explicit = os.environ.get("TREMORCOSIM_CACHE")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or (Path.home() / ".cache")
    return Path(base) / "tremor-cosim"


def compiler() -> str | None:
    """The C compiler to use, or None when there is none."""
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


def processor_identity() -> str:
    """The processor's model and instruction-set flags (Linux), else the platform's words: a
    ``-march=native`` build is valid only on the processor it was made on."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        lines = []
    wanted = {}
    for line in lines:
        key, _, value = line.partition(":")
        key = key.strip()
        if key in ("model name", "flags", "Features") and key not in wanted:
            wanted[key] = value.strip()
    return " | ".join(wanted.values()) or f"{platform.machine()} {platform.processor()}"


def build_library(source: Path, flags: tuple[str, ...], error: type[Exception]) -> ctypes.CDLL:
    """The loaded library of ``source`` compiled with ``flags`` (linked with ``-lm``), built
    first if no cached build exists; raises ``error`` (no compiler, a failing build, no
    writable folder, a library that does not load)."""
    cc = compiler()
    if cc is None:
        raise error(f"no C compiler found (set CC) to build {source.name}")
    identity = processor_identity() if NATIVE_FLAG in flags else ""
    key = hashlib.sha256(source.read_bytes() + " ".join((cc, *flags, identity)).encode()).hexdigest()[:16]
    for folder in (cache_dir(), Path(tempfile.gettempdir()) / "tremor-cosim"):
        target = folder / f"{source.stem}-{key}.so"
        if not target.is_file():
            try:
                folder.mkdir(parents=True, exist_ok=True)
                fd, partial = tempfile.mkstemp(suffix=".so", dir=folder)
                os.close(fd)
            except OSError:
                continue  # not writable: the next folder
            cmd = [cc, *flags, "-o", partial, str(source), "-lm"]
            try:
                result = subprocess.run(cmd, capture_output=True, text=True)
                failure = result.stderr if result.returncode != 0 else None
            except OSError as exc:  # no such compiler
                failure = str(exc)
            if failure is not None:
                os.unlink(partial)
                raise error(f"compiling {source.name} failed ({' '.join(cmd)}):\n{failure}")
            os.replace(partial, target)
        try:
            return ctypes.CDLL(str(target))
        except OSError as exc:
            raise error(f"loading {target} failed: {exc}") from exc
    raise error(f"no writable folder for the compiled {source.name} ({cache_dir()}, the temporary directory)")
