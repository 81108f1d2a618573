"""The private dialect: ``guidance.xml`` generated with pymavlink's mavgen, cached, loaded.

Never touches pymavlink's process-wide dialect state (no ``mavutil.set_dialect``, no
``MAVLINK_DIALECT``): :func:`load_dialect` generates ``guidance.xml`` (which includes
``ardupilotmega.xml`` and through it ``common.xml``, so ArduPilot's own messages such
as WIND decode) into a per-user cache, with its bytecode, and imports the result by
file path under a private module name. The only module of the project that imports
pymavlink.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.metadata
import importlib.util
import io
import logging
import os
import re
import shutil
import sys
import tempfile
import threading
from collections.abc import Mapping
from pathlib import Path
from types import ModuleType

from companion.errors import DialectError

log = logging.getLogger(__name__)

__all__ = ["dialect_cache_dir", "load_dialect"]

_DIALECT_XML = Path(__file__).with_name("guidance.xml")
_DIALECT_BASENAME = "guidance"
#: Bump when the way the dialect is generated changes, to invalidate old caches.
_GENERATOR_REVISION = "1"
_dialect_lock = threading.Lock()
_dialect: ModuleType | None = None


def dialect_cache_dir() -> Path:
    """Root of the generated-dialect cache.

    ``$FISHER_GUIDANCE_CACHE`` if set, else ``$XDG_CACHE_HOME/fisher-guidance`` or
    ``~/.cache/fisher-guidance``; dialects live under ``<root>/dialects/<hash>/``.
    """
    env = os.environ.get("FISHER_GUIDANCE_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "fisher-guidance"


def _pymavlink_version() -> str:
    try:
        return importlib.metadata.version("pymavlink")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - odd installs
        import pymavlink

        return str(getattr(pymavlink, "__version__", "unknown"))


def _include_names(xml_text: str) -> list[str]:
    return re.findall(r"<include>\s*([^<\s]+)\s*</include>", xml_text)


def _find_definition(name: str) -> Path:
    """Locate one of pymavlink's shipped message definitions (``common.xml`` etc.)."""
    import pymavlink

    root = Path(pymavlink.__file__).resolve().parent
    candidates = [
        root / "message_definitions" / "v1.0" / name,
        root / "dialects" / "v20" / name,
        root.parent / "message_definitions" / "v1.0" / name,
    ]
    for path in candidates:
        if path.is_file():
            return path
    raise DialectError(f"pymavlink ships no {name} (looked in {', '.join(map(str, candidates))})")


def _definition_closure(xml_path: Path) -> dict[str, Path]:
    """All XML files ``xml_path`` includes, transitively, from pymavlink's definitions."""
    found: dict[str, Path] = {}
    pending = _include_names(xml_path.read_text(encoding="utf-8"))
    while pending:
        name = pending.pop()
        if name in found:
            continue
        path = _find_definition(name)
        found[name] = path
        pending.extend(_include_names(path.read_text(encoding="utf-8")))
    return found


def _dialect_key(xml_text: bytes, includes: Mapping[str, Path]) -> str:
    digest = hashlib.sha256()
    digest.update(xml_text)
    digest.update(_pymavlink_version().encode())
    digest.update(_GENERATOR_REVISION.encode())
    for name in sorted(includes):
        digest.update(name.encode())
        digest.update(includes[name].read_bytes())
    return digest.hexdigest()[:16]


def _generate_into(target: Path, xml_text: bytes, includes: Mapping[str, Path]) -> None:
    """Run mavgen (Python, wire protocol 2.0) in ``target``; output ``guidance.py``."""
    from pymavlink.generator import mavgen, mavparse

    xml_file = target / f"{_DIALECT_BASENAME}.xml"
    xml_file.write_bytes(xml_text)
    for name, path in includes.items():
        shutil.copyfile(path, target / name)
    opts = mavgen.Opts(
        str(target / f"{_DIALECT_BASENAME}.py"),
        wire_protocol=mavparse.PROTOCOL_2_0,
        language="Python3",
        validate=True,
    )
    chatter = io.StringIO()
    try:
        with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
            ok = mavgen.mavgen(opts, [str(xml_file)])
    except (Exception, SystemExit) as exc:  # mavgen calls sys.exit on invalid XML
        raise DialectError(f"mavgen failed on guidance.xml: {exc}\n{chatter.getvalue()}") from exc
    log.debug("mavgen output:\n%s", chatter.getvalue())
    if not ok or not (target / f"{_DIALECT_BASENAME}.py").is_file():
        raise DialectError(f"mavgen failed on guidance.xml:\n{chatter.getvalue()}")
    _compile_bytecode(target / f"{_DIALECT_BASENAME}.py")


def _compile_bytecode(module_file: Path) -> None:
    """Write the module's .pyc next to it, whatever PYTHONDONTWRITEBYTECODE says.

    The generated module is ~2 MB of source: compiling it at every import costs
    ~110 MB of peak memory (the AST) and a second of CPU; loading the .pyc, ~6 MB.
    Best effort: a read-only cache just imports from source.
    """
    import py_compile

    cfile = importlib.util.cache_from_source(str(module_file))
    if Path(cfile).is_file():
        return
    try:
        py_compile.compile(str(module_file), cfile=cfile, doraise=True)
    except (OSError, py_compile.PyCompileError) as exc:
        log.debug("could not write bytecode for %s: %s", module_file, exc)


def _ensure_generated(
    cache_root: Path, key: str, xml_text: bytes, includes: Mapping[str, Path]
) -> Path:
    """Return the directory holding the generated module, generating it if needed.

    Generation happens in a private temporary directory that is then renamed into
    place, so concurrent processes either see a complete directory or none.
    """
    parent = cache_root / "dialects"
    final = parent / key
    module_file = final / f"{_DIALECT_BASENAME}.py"
    if module_file.is_file():
        return final
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=parent))
    try:
        _generate_into(tmp, xml_text, includes)
        try:
            os.rename(tmp, final)
        except OSError:
            if not module_file.is_file():
                # A stale, incomplete directory (not made by this code): replace it.
                shutil.rmtree(final, ignore_errors=True)
                os.rename(tmp, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


def _import_generated(module_file: Path, key: str) -> ModuleType:
    _compile_bytecode(module_file)  # caches generated before bytecode was written
    name = f"_fisher_guidance_dialect_{key}"
    spec = importlib.util.spec_from_file_location(name, module_file)
    if spec is None or spec.loader is None:
        raise DialectError(f"cannot import generated dialect {module_file}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise DialectError(
            f"generated dialect {module_file} does not import ({exc}); delete its directory"
        ) from exc
    return module


def load_dialect() -> ModuleType:
    """The generated ``guidance`` dialect module (generated on first use, then cached).

    Raises :class:`~companion.errors.DialectError` when it cannot be generated or
    imported. An unwritable cache falls back to a temporary directory with a warning.
    """
    global _dialect
    with _dialect_lock:
        if _dialect is not None:
            return _dialect
        try:
            xml_text = _DIALECT_XML.read_bytes()
        except OSError as exc:
            raise DialectError(f"cannot read {_DIALECT_XML.name}: {exc}") from exc
        includes = _definition_closure(_DIALECT_XML)
        key = _dialect_key(xml_text, includes)
        root = dialect_cache_dir()
        try:
            directory = _ensure_generated(root, key, xml_text, includes)
        except OSError as exc:
            fallback = Path(tempfile.mkdtemp(prefix="fisher-guidance-"))
            log.warning("dialect cache %s unusable (%s); generating in %s", root, exc, fallback)
            directory = _ensure_generated(fallback, key, xml_text, includes)
        _dialect = _import_generated(directory / f"{_DIALECT_BASENAME}.py", key)
        return _dialect
