"""An ``.npz`` read only after its declared sizes are checked: a zip bomb is refused before a
byte of its arrays is allocated.

:func:`declared_arrays` opens the archive (a regular file of at most ``max_bytes``, through
:func:`~fixedtime_robot.files.inputs.open_regular`), reads each member's zip header and the
header of the ``.npy`` inside it (a few hundred bytes: the shape and the dtype), and refuses
members that are not ``.npy``, dtypes that are not real numbers (``allowed`` names the
exceptions, e.g. a text id), a zip member whose size disagrees with its array's, and a sum of
declared sizes above ``max_array_bytes``. :func:`load_npz` then loads the arrays it declared.
"""

from __future__ import annotations

import os
import zipfile
import zlib
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from ..exceptions import FixedTimeRobotError
from .inputs import ErrorType, open_regular

__all__ = ["Declared", "declared_arrays", "load_npz", "MAX_NPZ_BYTES", "MAX_ARRAY_BYTES"]

#: the size cap of an .npz file [bytes]
MAX_NPZ_BYTES = 2 * 2**30
#: the cap of the arrays an .npz declares, in all [bytes]
MAX_ARRAY_BYTES = 2 * 2**30
_REAL = "fiu"  # float, signed and unsigned integer kinds


@dataclass(frozen=True)
class Declared:
    """What one member of an ``.npz`` says it holds.

    Attributes:
        shape: the array's shape.
        dtype: its dtype.
        nbytes: its size once loaded [bytes].
    """

    shape: tuple[int, ...]
    dtype: np.dtype
    nbytes: int


def _header(fh: object, name: str, where: str, error: ErrorType) -> Declared:
    fmt = np.lib.format
    try:
        version = fmt.read_magic(fh)
        if version == (1, 0):
            shape, _, dtype = fmt.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, _, dtype = fmt.read_array_header_2_0(fh)
        else:
            raise error(f"{where}: {name} is .npy version {version}, not 1.0 or 2.0")
    except FixedTimeRobotError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise error(f"{where}: {name} has no readable .npy header ({exc})") from None
    if dtype.hasobject:
        raise error(f"{where}: {name} holds Python objects, not numbers")
    count = 1
    for k in shape:
        count *= int(k)
    return Declared(tuple(int(k) for k in shape), dtype, count * dtype.itemsize)


def declared_arrays(path: str | os.PathLike[str], what: str, *, error: ErrorType,
                    allowed: Collection[str] = (), max_bytes: int = MAX_NPZ_BYTES,
                    max_array_bytes: int | None = None) -> dict[str, Declared]:
    """The arrays an ``.npz`` declares, checked before any is loaded.

    Args:
        path: the file.
        what: what it is, for the messages (``"result.npz"``).
        error: the error class of every refusal.
        allowed: names of members that may hold text (any other must be real numbers).
        max_bytes: the file's size cap [bytes].
        max_array_bytes: the cap of the declared arrays, in all [bytes] (default
            :data:`MAX_ARRAY_BYTES`).

    Returns:
        Each member's :class:`Declared`, by name (without ``.npy``).

    Raises:
        FixedTimeRobotError: (``error``) not a regular file, too large, not a zip of ``.npy``
            members, a complex or other non-real dtype, a member whose zip size disagrees
            with its header, or declared arrays above ``max_array_bytes`` in all.
    """
    where = f"{what} {path}"
    out: dict[str, Declared] = {}
    with open_regular(path, what, max_bytes=max_bytes, error=error) as fh:
        try:
            with zipfile.ZipFile(fh) as zf:
                for info in zf.infolist():
                    if not info.filename.endswith(".npy"):
                        raise error(f"{where}: member {info.filename!r} is not an .npy array")
                    name = info.filename[:-4]
                    with zf.open(info) as member:
                        d = _header(member, name, where, error)
                        head = member.tell()
                    if d.dtype.kind not in _REAL and not (name in allowed
                                                          and d.dtype.kind == "U"):
                        raise error(f"{where}: {name} is of dtype {d.dtype}, not real numbers")
                    if info.file_size != head + d.nbytes:
                        raise error(f"{where}: {name} declares {d.shape} {d.dtype} "
                                    f"({d.nbytes} bytes) in a member of {info.file_size} bytes")
                    out[name] = d
        except FixedTimeRobotError:
            raise
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            raise error(f"{where}: not a readable .npz ({type(exc).__name__}: {exc})") \
                from None
    total = sum(d.nbytes for d in out.values())
    if max_array_bytes is None:
        max_array_bytes = MAX_ARRAY_BYTES
    if total > max_array_bytes:
        raise error(f"{where} declares {total / 2**20:.0f} MiB of arrays, more than the "
                    f"{max_array_bytes / 2**20:g} MiB a {what} may hold; it is refused before "
                    "loading")
    return out


def load_npz(path: str | os.PathLike[str], names: Collection[str], what: str, *,
             error: ErrorType) -> dict[str, np.ndarray]:
    """Load the arrays ``names`` of an ``.npz`` whose sizes :func:`declared_arrays` checked.

    Args:
        path: the file.
        names: the members to load (present ones only).
        what: what it is, for the messages.
        error: the error class.

    Returns:
        The arrays by name.

    Raises:
        FixedTimeRobotError: (``error``) a damaged archive.
    """
    try:
        with open_regular(path, what, max_bytes=MAX_NPZ_BYTES, error=error) as fh, \
                np.load(fh, allow_pickle=False) as z:
            return {k: z[k] for k in names if k in z.files}
    except FixedTimeRobotError:
        raise
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        raise error(f"{what} {path}: damaged ({type(exc).__name__}: {exc})") from None
