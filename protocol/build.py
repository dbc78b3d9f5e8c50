"""Run pymavlink's mavgen on the balancebot dialect, for Python (the bench) and C (the firmware).

Usage as a script (the firmware Makefile calls it):
    python -m protocol c OUT_DIR            # C headers into OUT_DIR/balancebot/...
    python -m protocol python OUT_DIR  # OUT_DIR/balancebot.py
"""
from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import importlib.util
import os
import shutil
import sys
import tempfile
from pathlib import Path
from types import ModuleType

DIALECT_NAME = "balancebot"
DIALECT_XML = Path(__file__).with_name("balancebot.xml")
# common.xml includes standard.xml, which includes minimal.xml.
_INCLUDED_XML = ("common.xml", "standard.xml", "minimal.xml")
_STAMP = ".fingerprint"
_loaded: ModuleType | None = None


class ProtocolBuildError(RuntimeError):
    """mavgen could not build the dialect (bad XML, missing pymavlink)."""


def build_root() -> Path:
    """Directory for generated files: $BALANCEBOT_BUILD, the checkout's build/, or a user cache."""
    env = os.environ.get("BALANCEBOT_BUILD")
    if env:
        return Path(env)
    checkout = Path(__file__).resolve().parent.parent
    if (checkout / "pyproject.toml").is_file() and (checkout / "firmware").is_dir():
        return checkout / "build"
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return cache / "balancebot"


def _pymavlink_dir() -> Path:
    try:
        import pymavlink
    except ImportError as exc:  # pragma: no cover - dependency of the package
        raise ProtocolBuildError("pymavlink is not installed: pip install pymavlink") from exc
    return Path(pymavlink.__file__).resolve().parent


def _fingerprint(lang: str) -> str:
    digest = hashlib.sha256(DIALECT_XML.read_bytes())
    digest.update(lang.encode())
    for name in _INCLUDED_XML:
        digest.update((_pymavlink_dir() / "dialects" / "v20" / name).read_bytes())
    return digest.hexdigest()


def _stage_xml(into: Path) -> Path:
    """Copy the dialect and the standard XML it includes side by side, as mavgen resolves includes."""
    into.mkdir(parents=True, exist_ok=True)
    shutil.copy(DIALECT_XML, into / DIALECT_XML.name)
    for name in _INCLUDED_XML:
        shutil.copy(_pymavlink_dir() / "dialects" / "v20" / name, into / name)
    return into / DIALECT_XML.name


def _run_mavgen(lang: str, xml: Path, output: Path) -> None:
    from pymavlink.generator import mavgen

    opts = mavgen.Opts(str(output), wire_protocol="2.0", language=lang, validate=True, strict_units=True)
    try:
        with contextlib.redirect_stdout(sys.stderr):   # mavgen narrates on stdout: keep that for results
            ok = mavgen.mavgen(opts, [str(xml)])
    except Exception as exc:  # mavgen raises bare Exceptions on bad XML
        raise ProtocolBuildError(f"mavgen failed on {DIALECT_XML}: {exc}") from exc
    if ok is False:
        raise ProtocolBuildError(f"mavgen rejected {DIALECT_XML} (see the messages above)")


@contextlib.contextmanager
def _locked(directory: Path):
    directory.mkdir(parents=True, exist_ok=True)
    with open(directory / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def _up_to_date(out_dir: Path, lang: str) -> bool:
    stamp = out_dir / _STAMP
    return stamp.is_file() and stamp.read_text() == _fingerprint(lang)


def _generate(lang: str, out_dir: Path, target: str) -> Path:
    """Generate into out_dir atomically (parallel test workers may race), unless up to date."""
    out_dir = Path(out_dir)
    with _locked(out_dir.parent):
        if not _up_to_date(out_dir, lang):
            with tempfile.TemporaryDirectory(dir=out_dir.parent) as tmp:
                xml = _stage_xml(Path(tmp) / "xml")
                staged = Path(tmp) / "out"
                staged.mkdir()
                _run_mavgen(lang, xml, staged / target if lang == "Python3" else staged)
                (staged / _STAMP).write_text(_fingerprint(lang))
                if out_dir.exists():
                    shutil.rmtree(out_dir)
                os.replace(staged, out_dir)
    return out_dir


def generate_python(out_dir: Path | None = None) -> Path:
    """Build the Python dialect module; returns the path of balancebot.py."""
    out_dir = Path(out_dir) if out_dir else build_root() / "protocol" / "python"
    return _generate("Python3", out_dir, f"{DIALECT_NAME}.py") / f"{DIALECT_NAME}.py"


def generate_c(out_dir: Path | None = None) -> Path:
    """Build the C headers; returns the include directory (holding balancebot/, common/, ...)."""
    out_dir = Path(out_dir) if out_dir else build_root() / "protocol" / "c"
    return _generate("C", out_dir, "")


def dialect() -> ModuleType:
    """The generated pymavlink module of the dialect, built when missing or stale."""
    global _loaded
    if _loaded is None:
        path = generate_python()
        spec = importlib.util.spec_from_file_location(f"balancebot_mavlink_{DIALECT_NAME}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _loaded = module
    return _loaded


def install_into_pymavlink() -> Path:
    """Put the generated dialect beside pymavlink's own (dialects/v20), so that its tools
    (mavlogdump.py --dialect balancebot, MAVExplorer, mavutil) decode our messages."""
    target_dir = _pymavlink_dir() / "dialects" / "v20"
    source = generate_python()
    for src, name in ((source, f"{DIALECT_NAME}.py"), (DIALECT_XML, DIALECT_XML.name)):
        target = target_dir / name
        if target.is_file() and target.read_bytes() == src.read_bytes():
            continue
        tmp = target_dir / f".{name}.{os.getpid()}.tmp"   # parallel installers never share a file
        shutil.copy(src, tmp)
        os.replace(tmp, target)
    return target_dir / f"{DIALECT_NAME}.py"


def main(argv: list[str] | None = None) -> int:
    """Command line: generate C or Python into a directory, or install into pymavlink."""
    parser = argparse.ArgumentParser(prog="python -m protocol", description=__doc__.splitlines()[0])
    parser.add_argument("lang", choices=("c", "python", "install"))
    parser.add_argument("out_dir", type=Path, nargs="?")
    args = parser.parse_args(argv)
    if args.lang != "install" and args.out_dir is None:
        parser.error(f"{args.lang} needs OUT_DIR")
    try:
        if args.lang == "install":
            path = install_into_pymavlink()
        else:
            path = generate_c(args.out_dir) if args.lang == "c" else generate_python(args.out_dir)
    except ProtocolBuildError as exc:
        print(f"protocol: {exc}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
