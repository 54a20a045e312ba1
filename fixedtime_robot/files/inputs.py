"""Every input file is read here, one way: the URDF, the controller file, the bounds JSON, the
realism profile and the CSVs (references, disturbances).

- Only regular files are read (a FIFO would block forever, ``/dev/zero`` never ends), and only
  up to a size cap: :func:`read_bytes` opens without blocking, checks the open file itself with
  ``fstat`` and reads at most the cap.
- Text is decoded alike everywhere (:func:`decode_text`): a byte-order mark picks UTF-8, -16
  or -32, otherwise UTF-8; binary files and other encodings are refused, naming the offset.
- JSON and TOML documents (:func:`load_document`) refuse non-finite numbers (``NaN``,
  ``Infinity``, ``1e400``) and nesting deeper than :data:`MAX_DEPTH`, and are checked against a
  JSON Schema (the ``jsonschema`` library, with finite numbers and tuples as arrays:
  :func:`check_document`); the error names the file, the key and the valid range.
- CSV tables (:func:`read_table`) need a header row that starts with the time and names each
  column once; every cell is a finite number.

Every error is one line and derives from the package's root error (the caller picks the class).
"""

from __future__ import annotations

import csv
import errno
import io
import json
import math
import numbers
import os
import stat
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import FixedTimeRobotError, InvalidArgumentError
from .grammar import parse_float

__all__ = ["MAX_DEPTH", "MAX_DOCUMENT_BYTES", "MAX_TABLE_BYTES", "MAX_URDF_BYTES", "Table",
           "TIME_COLUMNS", "file_kind", "read_bytes", "open_regular", "decode_text",
           "parse_document", "load_document", "check_document", "read_table", "number",
           "integer", "one_of", "array_of", "nullable"]

#: the deepest nesting of lists and objects a JSON or TOML document may have
MAX_DEPTH = 32
#: size caps [bytes]
MAX_URDF_BYTES = 256 * 2**20
MAX_DOCUMENT_BYTES = 16 * 2**20
MAX_TABLE_BYTES = 64 * 2**20
#: the header names the first column of a table may have
TIME_COLUMNS = ("t", "time", "t [s]", "time [s]")

ErrorType = type[FixedTimeRobotError]

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def file_kind(mode: int) -> str:
    """What a ``st_mode`` is, in words (``"a FIFO (named pipe)"``, ...; "a regular file")."""
    return next((name for test, name in _KINDS if test(mode)), "a regular file")


def _open_error(p: Path, what: str, exc: OSError, error: ErrorType,
                missing: ErrorType | None) -> FixedTimeRobotError:
    if exc.errno == errno.ENOENT:
        return (missing or error)(f"{what} not found: {p}; check the path")
    if exc.errno == errno.ELOOP:
        return error(f"{what} {p}: too many levels of symbolic links (a symlink loop); point "
                     "the link at the file")
    return error(f"{what} {p}: cannot read it ({exc.strerror or exc})")


def read_bytes(path: str | os.PathLike[str], what: str, *, max_bytes: int,
               error: ErrorType = InvalidArgumentError,
               missing: ErrorType | None = None) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``, refusing anything else at once.

    Args:
        path: the file (a symlink to a regular file is followed).
        what: what it should be, for the messages (e.g. ``"controller file"``).
        max_bytes: the size cap [bytes].
        error: the error class for every refusal.
        missing: the error class when the file does not exist (default ``error``).

    Returns:
        The file's content.

    Raises:
        FixedTimeRobotError: (``error``/``missing``) missing, a directory, a FIFO, a device or
            a socket, a symlink loop, unreadable, or larger than ``max_bytes``.
    """
    p = Path(path)
    try:
        with open_regular(p, what, max_bytes=max_bytes, error=error, missing=missing) as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise _open_error(p, what, exc, error, missing) from None
    if len(data) > max_bytes:  # it grew while being read
        raise error(f"{what} {p} has more than the {max_bytes / 2**20:g} MiB a {what} may have")
    return data


def open_regular(path: str | os.PathLike[str], what: str, *, max_bytes: int,
                 error: ErrorType = InvalidArgumentError,
                 missing: ErrorType | None = None) -> io.BufferedReader:
    """A regular file of at most ``max_bytes``, opened for reading (binary), with the checks of
    :func:`read_bytes` made on the open file itself; for files read in parts (an ``.npz``).

    Args:
        path: the file (a symlink to a regular file is followed).
        what: what it should be, for the messages.
        max_bytes: the size cap [bytes].
        error: the error class for every refusal.
        missing: the error class when the file does not exist (default ``error``).

    Returns:
        The open file (the caller closes it).

    Raises:
        FixedTimeRobotError: (``error``/``missing``) what :func:`read_bytes` refuses.
    """
    p = Path(path)
    try:  # no blocking on a FIFO, and the kind is that of what was opened (fstat), not a guess
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        if exc.errno == errno.EISDIR:
            raise error(f"{what} {p} is a directory, not a file; give the file") from None
        raise _open_error(p, what, exc, error, missing) from None
    try:
        st = os.fstat(fd)
    except OSError as exc:
        os.close(fd)
        raise _open_error(p, what, exc, error, missing) from None
    if not stat.S_ISREG(st.st_mode) or st.st_size > max_bytes:
        os.close(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{what} {p} is {file_kind(st.st_mode)}, not a regular file; give a "
                        "regular file")
        raise error(f"{what} {p} has {st.st_size / 2**20:.1f} MiB, more than the "
                    f"{max_bytes / 2**20:g} MiB a {what} may have")
    return os.fdopen(fd, "rb")  # type: ignore[return-value]


_BOMS = ((b"\xef\xbb\xbf", "utf-8"), (b"\xff\xfe\x00\x00", "utf-32-le"),
         (b"\x00\x00\xfe\xff", "utf-32-be"), (b"\xff\xfe", "utf-16-le"),
         (b"\xfe\xff", "utf-16-be"))


def decode_text(data: bytes, where: str, error: ErrorType = InvalidArgumentError) -> str:
    """Text from bytes: a byte-order mark picks UTF-8, -16 or -32 (and is dropped), else UTF-8.

    Args:
        data: the bytes.
        where: the file, for the message.
        error: the error class.

    Returns:
        The text, without a byte-order mark.

    Raises:
        FixedTimeRobotError: (``error``) binary data (a NUL byte) or not valid text.
    """
    encoding, start = "utf-8", 0
    for bom, enc in _BOMS:
        if data.startswith(bom):
            encoding, start = enc, len(bom)
            break
    body = data[start:]
    nul = body.find(b"\x00") if encoding == "utf-8" else -1
    if nul >= 0:
        raise error(f"{where} is binary, not text (a NUL byte at offset {nul + start}); give "
                    "a text file")
    try:
        return body.decode(encoding)
    except UnicodeDecodeError as exc:
        raise error(f"{where} is not {encoding.upper()} text (byte 0x{body[exc.start]:02x} at "
                    f"offset {exc.start + start}); save it as UTF-8") from None


# ----------------------------------------------------------------------------- documents
def _finite_float(text: str) -> float:
    x = float(text)
    if not math.isfinite(x):
        raise ValueError(f"the number {text} is not finite (out of the float range)")
    return x


def _no_constant(text: str) -> Any:
    raise ValueError(f"{text} is not a finite number; JSON numbers must be finite")


def _depth(doc: Any) -> int:
    """The nesting depth of lists and mappings (iterative: any depth, no recursion)."""
    deepest, stack = 0, [(doc, 1)]
    while stack:
        x, d = stack.pop()
        if isinstance(x, Mapping):
            items: Any = x.values()
        elif isinstance(x, (list, tuple)):
            items = x
        else:
            continue
        deepest = max(deepest, d)
        if deepest > MAX_DEPTH:
            return deepest
        stack.extend((v, d + 1) for v in items)
    return deepest


def parse_document(text: str, where: str, toml: bool = False,
                   error: ErrorType = InvalidArgumentError) -> Any:
    """Parse JSON (or TOML) text: finite numbers only, nesting at most :data:`MAX_DEPTH`.

    Raises:
        FixedTimeRobotError: (``error``) malformed, a non-finite number, or too deep.
    """
    deep = error(f"{where} is nested more than {MAX_DEPTH} levels deep; a "
                 f"{'TOML' if toml else 'JSON'} file here has a few levels")
    try:
        if toml:
            import tomllib

            doc = tomllib.loads(text, parse_float=_finite_float)
        else:
            doc = json.loads(text, parse_constant=_no_constant, parse_float=_finite_float)
    except RecursionError:
        raise deep from None
    except ValueError as exc:  # JSONDecodeError, TOMLDecodeError, the hooks', int digits
        raise error(f"{where} is not valid {'TOML' if toml else 'JSON'}: "
                    f"{' '.join(str(exc).split())}") from None
    if _depth(doc) > MAX_DEPTH:
        raise deep
    return doc


def load_document(path: str | os.PathLike[str], what: str, schema: Mapping[str, Any] | None
                  = None, *, error: ErrorType = InvalidArgumentError,
                  missing: ErrorType | None = None,
                  max_bytes: int = MAX_DOCUMENT_BYTES) -> Any:
    """Read a JSON document (TOML for a ``.toml`` file) and check it against ``schema``.

    Args:
        path: the file.
        what: what it should be, for the messages.
        schema: a JSON Schema (see :func:`check_document`), or None.
        error: the error class of every refusal.
        missing: the error class when the file does not exist (default ``error``).
        max_bytes: the size cap [bytes].

    Returns:
        The parsed document.

    Raises:
        FixedTimeRobotError: what :func:`read_bytes`, :func:`decode_text` and
            :func:`check_document` refuse, malformed text, a non-finite number, deep nesting.
    """
    p = Path(path)
    where = f"{what} {p}"
    text = decode_text(read_bytes(p, what, max_bytes=max_bytes, error=error, missing=missing),
                       where, error)
    doc = parse_document(text, where, p.suffix.lower() == ".toml", error)
    if schema is not None:
        check_document(doc, schema, where, error)
    return doc


# ----------------------------------------------------------------------------- schemas
def _is_number(checker: Any, x: Any) -> bool:
    return (isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))
            and math.isfinite(x))


def _is_integer(checker: Any, x: Any) -> bool:  # 2.0 is an integer, as in JSON Schema
    return _is_number(checker, x) and float(x).is_integer()


def _is_array(checker: Any, x: Any) -> bool:
    return isinstance(x, (list, tuple)) or (isinstance(x, np.ndarray) and x.ndim >= 1)


_VALIDATORS: dict[int, Any] = {}


def _validator(schema: Mapping[str, Any]) -> Any:
    """A Draft 2020-12 validator whose numbers are finite reals (not booleans, numpy
    included) and whose arrays include tuples; built once per schema."""
    v = _VALIDATORS.get(id(schema))
    if v is None:
        from jsonschema import Draft202012Validator, validators

        checker = Draft202012Validator.TYPE_CHECKER.redefine_many(
            {"number": _is_number, "integer": _is_integer, "array": _is_array})
        cls = validators.extend(Draft202012Validator, type_checker=checker)
        v = _VALIDATORS[id(schema)] = cls(schema)
    return v


def _show(x: Any) -> str:
    text = repr(x) if not isinstance(x, (dict, list)) else json.dumps(x, default=repr)
    return text if len(text) <= 60 else text[:57] + "..."


def _key(path: Any) -> str:
    """``gains.K0``, ``armature[1]``: where a value sits in a document."""
    out = ""
    for k in path:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out


def check_document(doc: Any, schema: Mapping[str, Any], where: str,
                   error: ErrorType = InvalidArgumentError) -> None:
    """Check ``doc`` against a JSON Schema; the first error in one line.

    The schema's ``description`` of each value says what it must be (``"a number > 0 [s]"``):
    the message is ``WHERE: KEY must be DESCRIPTION, got VALUE``.

    Args:
        doc: the document (JSON types; tuples and numpy arrays count as arrays, numpy numbers
            as numbers, and a number must be finite).
        schema: the schema.
        where: the file (or the argument), for the message.
        error: the error class.

    Raises:
        FixedTimeRobotError: (``error``) the first violation, by position in the document.
    """
    errors = list(_validator(schema).iter_errors(doc))
    if not errors:
        return
    def first(es: Any) -> Any:
        return min(es, key=lambda x: (len(x.absolute_path), [str(k) for k in x.absolute_path]))

    def inside(c: Any, e: Any) -> bool:  # of the form it has, failing inside it
        return len(c.absolute_path) > len(e.absolute_path) or c.validator in (
            "additionalProperties", "required")

    e = first(errors)
    while e.validator == "anyOf" and any(inside(c, e) for c in e.context):
        e = first([c for c in e.context if inside(c, e)])
    key = _key(e.absolute_path)
    if e.validator == "required":
        name = next(n for n in e.validator_value if isinstance(e.instance, Mapping)
                    and n not in e.instance)
        desc = e.schema.get("properties", {}).get(name, {}).get("description", "given")
        raise error(f"{where}: {_key([*e.absolute_path, name])} is missing; it must be {desc}")
    if e.validator == "additionalProperties" and e.validator_value is False:
        known = list(e.schema.get("properties", {}))
        extra = next(k for k in e.instance if k not in known)
        raise error(f"{where}: unknown key {_key([*e.absolute_path, extra])}; the keys "
                    f"{'of ' + key if key else 'here'} are {', '.join(known)}")
    desc = e.schema.get("description")
    if desc is None:
        raise error(f"{where}: {key or 'the document'}: {e.message}")
    raise error(f"{where}: {key or 'the document'} must be {desc}, got {_show(e.instance)}")


def number(desc: str, **ranges: float) -> dict[str, Any]:
    """A schema: a finite number with JSON Schema ranges (``minimum``, ``exclusiveMinimum``,
    ...), described as ``desc``."""
    return {"type": "number", "description": desc, **ranges}


def integer(desc: str, **ranges: int) -> dict[str, Any]:
    """A schema: an integer with ranges."""
    return {"type": "integer", "description": desc, **ranges}


def array_of(item: Mapping[str, Any], desc: str, **more: Any) -> dict[str, Any]:
    """A schema: an array, each of its items matching ``item``."""
    return {"type": "array", "items": dict(item), "description": desc, **more}


def one_of(desc: str, *options: Mapping[str, Any]) -> dict[str, Any]:
    """A schema: any of ``options`` (described as a whole)."""
    return {"anyOf": [dict(o) for o in options], "description": desc}


def nullable(schema: Mapping[str, Any], desc: str | None = None) -> dict[str, Any]:
    """A schema: ``schema`` or null."""
    return one_of(desc or f"{schema['description']} or null", {"type": "null"}, schema)


# ----------------------------------------------------------------------------- tables
@dataclass(frozen=True)
class Table:
    """A CSV table: the header and the numbers.

    Attributes:
        header: the column names, the time first.
        data: the numbers ``(rows, columns)``.
        source: the file.
    """

    header: tuple[str, ...]
    data: NDArray[np.float64]
    source: str

    def column(self, name: str) -> NDArray[np.float64]:
        """One column by name, ``(rows,)``."""
        return self.data[:, self.header.index(name)]


def _finite_cells(row: list[str], line: int, where: str, error: ErrorType) -> list[float]:
    try:
        values = [parse_float(x) for x in row]  # the one grammar: ASCII decimals
    except ValueError:
        raise error(f"{where}: row {line} is not all numbers: {row}") from None
    if "_" in "".join(row) or not all(map(math.isfinite, values)):
        raise error(f"{where}: row {line} has a value that is not a finite decimal number: "
                    f"{row}")
    return values


def read_table(path: str | os.PathLike[str], what: str, *, min_rows: int = 1,
               error: ErrorType = InvalidArgumentError, missing: ErrorType | None = None,
               max_bytes: int = MAX_TABLE_BYTES) -> Table:
    """Read a CSV table: a header row (the time first, each name once), then rows of numbers.

    Lines whose first cell starts with ``#`` are comments; blank lines are skipped.

    Args:
        path: the file.
        what: what it should be, for the messages (``"reference file"``).
        min_rows: the fewest rows of numbers.
        error: the error class of every refusal.
        missing: the error class when the file does not exist (default ``error``).
        max_bytes: the size cap [bytes].

    Returns:
        The :class:`Table`.

    Raises:
        FixedTimeRobotError: (``error``) what :func:`read_bytes` and :func:`decode_text`
            refuse; no header row, a first column that is not the time, a repeated or empty
            column name, a row of another length, a cell that is not a finite number, fewer
            than ``min_rows`` rows.
    """
    p = Path(path)
    where = str(p)
    text = decode_text(read_bytes(p, what, max_bytes=max_bytes, error=error, missing=missing),
                       f"{what} {p}", error)
    try:
        rows = [(i, r) for i, r in enumerate(csv.reader(io.StringIO(text, newline="")), 1)
                if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    except csv.Error as exc:
        raise error(f"{where}: not a CSV file: {exc}") from None
    if not rows:
        raise error(f"{where}: no rows; expected a header row ({TIME_COLUMNS[0]}, ...) and "
                    "rows of numbers")
    line, head = rows[0]
    header = tuple(h.strip() for h in head)
    if header[0].lower() not in TIME_COLUMNS:
        first = ("is numbers, not a header" if _all_numbers(header)
                 else f"starts with {header[0]!r}")
        raise error(f"{where}: the first column must be the time (a header row 't, ...' "
                    f"first); row {line} {first}")
    empty = [k + 1 for k, h in enumerate(header) if not h]
    if empty:
        raise error(f"{where}: header column {empty[0]} has no name")
    twice = sorted({h for h in header if header.count(h) > 1})
    if twice:
        raise error(f"{where}: the header names column {twice[0]!r} more than once; each "
                    "column must have its own name")
    if len(rows) - 1 < min_rows:
        raise error(f"{where}: expected a header row ({', '.join(header)}) and at least "
                    f"{min_rows} rows of numbers, got {len(rows) - 1}")
    data = np.empty((len(rows) - 1, len(header)))
    for k, (i, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise error(f"{where}: row {i} has {len(row)} values, the header has {len(header)}")
        data[k] = _finite_cells(row, i, where, error)
    return Table(header, data, where)


def _all_numbers(cells: tuple[str, ...]) -> bool:
    try:
        [float(c) for c in cells]
    except ValueError:
        return False
    return True
