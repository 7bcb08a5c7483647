"""Reading a TOML file that may be anything: every failure is one :class:`ConfigError` line."""

from __future__ import annotations

import stat
import tomllib
from pathlib import Path
from typing import Any

from snakeshape.errors import ConfigError

MAX_FILE_BYTES = 1 << 20
"""Largest spec or scenario file read (1 MiB; the shipped ones are under 4 KiB)."""

_BOMS = (
    (b"\xff\xfe\x00\x00", "UTF-32"),
    (b"\x00\x00\xfe\xff", "UTF-32"),
    (b"\xff\xfe", "UTF-16"),
    (b"\xfe\xff", "UTF-16"),
)


def read_toml_text(path: str | Path) -> str:
    """The text of ``path`` as UTF-8, refusing directories, devices, binaries and huge files."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise ConfigError(f"cannot read {p}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"{p} is a directory, not a TOML file")
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{p} is not a regular file")
    if st.st_size > MAX_FILE_BYTES:
        raise ConfigError(f"{p} has {st.st_size} bytes; the limit is {MAX_FILE_BYTES}")
    try:
        with p.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read {p}: {exc.strerror or exc}") from None
    return decode_toml_bytes(raw, str(p))


def decode_toml_bytes(raw: bytes, name: str) -> str:
    """``raw`` as text: UTF-8 (an optional BOM dropped); anything else is refused by name."""
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(f"{name} is larger than {MAX_FILE_BYTES} bytes")
    for bom, enc in _BOMS:
        if raw.startswith(bom):
            raise ConfigError(f"{name} is {enc} text; TOML files must be UTF-8 (save it as UTF-8)")
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    if b"\x00" in raw:
        raise ConfigError(f"{name} is a binary file (it holds NUL bytes), not TOML text")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{name} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})"
        ) from None
    if not text.strip():
        raise ConfigError(f"{name} is empty")
    return text


def parse_toml(text: str, name: str) -> dict[str, Any]:
    """Parse TOML text; syntax errors become one line naming ``name`` and the position."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{name} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{name} is not valid TOML: nested too deeply") from None


def load_toml_file(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning every I/O, encoding and syntax error into :class:`ConfigError`."""
    return parse_toml(read_toml_text(path), str(path))
