"""
The reader contract: how sysid opens every file a user hands it.

Bags, their ``metadata.yaml``, data files (LVM, TDMS, CSV, MAT), params and model files and
excitation CSVs all come through here first, so that each is refused the same way, with
one line naming the file and what is wrong, before a library sees it:

- only regular files are read: a FIFO, a device (``/dev/zero``), a socket or a directory
  is refused before anything is read (links are followed to what they name);
- a file is read up to a bound (:data:`MAX_TEXT_BYTES` for YAML and other text files that
  are parsed whole, :data:`MAX_DATA_BYTES` for data files);
- text must be UTF-8;
- YAML is nested at most :data:`MAX_YAML_DEPTH` deep, expands (through its aliases) to at
  most :data:`MAX_YAML_NODES` nodes, and a mapping names each key once;
- a library's own exception (scipy.io, nptdms, lvm_read, apsw, yaml, csv) becomes that
  one line (:func:`library_errors`);
- every typed field is converted by one checked helper (:func:`field_number`,
  :func:`field_count`, :func:`field_vector`, :func:`field_text`).
"""
from __future__ import annotations

from collections.abc import Iterator
import contextlib
import math
import os
from pathlib import Path
import stat
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray
import yaml

from sysid.errors import ConfigError, DataFileError, SysidError

__all__ = ['MAX_CSV_FIELD', 'MAX_DATA_BYTES', 'MAX_TEXT_BYTES', 'MAX_YAML_DEPTH',
           'MAX_YAML_NODES', 'field_count', 'field_number', 'field_text', 'field_vector',
           'library_errors', 'load_yaml', 'parse_yaml', 'read_bytes', 'read_text',
           'regular_file']

#: Largest YAML or other text file parsed whole [bytes]: a params file is a few kB.
MAX_TEXT_BYTES = 16 * 2**20
#: Largest data file read [bytes]: its samples as floats must fit the machine's memory.
MAX_DATA_BYTES = 4 * 2**30
#: Deepest nesting of YAML mappings and sequences (a params file needs 4 or 5).
MAX_YAML_DEPTH = 64
#: Most YAML nodes after aliases are expanded (a "billion laughs" document is refused).
MAX_YAML_NODES = 1_000_000
#: Longest field of a CSV file [characters] (Python's csv default is 131072).
MAX_CSV_FIELD = 2**20

_KINDS = ((stat.S_ISDIR, 'a directory'), (stat.S_ISFIFO, 'a FIFO (named pipe)'),
          (stat.S_ISCHR, 'a character device'), (stat.S_ISBLK, 'a block device'),
          (stat.S_ISSOCK, 'a socket'))


def regular_file(path: str | os.PathLike[str], what: str,
                 error: type[SysidError] = DataFileError) -> Path:
    """
    Return ``path`` if it names a regular file (after links); ``error`` otherwise.

    Parameters
    ----------
    path : str or path-like
        The file a user named.
    what : str
        What the file is for, as the message says it ('params file', 'data file').
    error : type
        The SysidError subclass raised.

    """
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError as err:
        raise error(f'{what} {path}: no such file') from err
    except OSError as err:
        raise error(f'{what} {path}: cannot be read: {err.strerror or err}') from err
    if not stat.S_ISREG(mode):
        kind = next((text for test, text in _KINDS if test(mode)), 'not a regular file')
        raise error(f'{what} {path} is {kind}; name a regular file')
    return path


def read_bytes(path: str | os.PathLike[str], what: str, limit: int = MAX_DATA_BYTES,
               error: type[SysidError] = DataFileError) -> bytes:
    """Return the bytes of a regular file of at most ``limit`` bytes; ``error`` otherwise."""
    path = regular_file(path, what, error)
    try:
        with path.open('rb') as file:
            data = _read_at_most(file, limit + 1)  # a file that grows while read too
    except OSError as err:
        raise error(f'{what} {path}: cannot be read: {err.strerror or err}') from err
    if len(data) > limit:
        raise error(f'{what} {path} is larger than {_size(limit)}, the most read from such '
                    'a file; is it the right file?')
    return data


def _read_at_most(file: BinaryIO, count: int) -> bytes:
    """Read up to ``count`` bytes, allocating what the file holds, not ``count``."""
    # file.read(count) allocates count bytes at once: 4 GiB for every small file.
    data = file.read(min(count, os.fstat(file.fileno()).st_size + 1))
    if len(data) < count and (more := file.read(1)):  # it grows as it is read
        grown = bytearray(data + more)
        while len(grown) < count and (more := file.read(min(count - len(grown), 2**24))):
            grown += more
        return bytes(grown)
    return data


def read_text(path: str | os.PathLike[str], what: str, limit: int = MAX_TEXT_BYTES,
              error: type[SysidError] = DataFileError) -> str:
    """Return the UTF-8 text of a regular file (a BOM dropped); ``error`` otherwise."""
    data = read_bytes(path, what, limit, error)
    try:
        return data.decode('utf-8-sig')
    except UnicodeDecodeError as err:
        raise error(f'{what} {path} is not UTF-8 text (byte {err.start} is '
                    f'0x{data[err.start]:02x}); save it as UTF-8') from err


def load_yaml(path: str | os.PathLike[str], what: str,
              error: type[SysidError] = ConfigError) -> Any:
    """Read and parse a YAML file under the contract; ``error`` naming the file otherwise."""
    return parse_yaml(read_text(path, what, MAX_TEXT_BYTES, error), f'{what} {path}', error)


def parse_yaml(text: str, source: str, error: type[SysidError] = ConfigError) -> Any:
    """
    Parse YAML text safely (plain data only) within the depth, size and duplicate-key rules.

    ``source`` names the text in the message ('params file run.yaml').

    """
    try:
        loader = _CheckedLoader(text)  # its reader refuses control characters (NUL) here
    except yaml.YAMLError as err:
        raise error(f'{source} is not valid YAML: {_one_line(err)}') from err
    try:
        return loader.get_single_data()
    except yaml.YAMLError as err:
        raise error(f'{source} is not valid YAML: {_one_line(err)}') from err
    finally:
        loader.dispose()  # type: ignore[no-untyped-call]


class _CheckedLoader(yaml.SafeLoader):
    """SafeLoader that bounds nesting and expansion and refuses duplicate keys."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self._depth = 0
        self._sizes: dict[int, int] = {}

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise yaml.composer.ComposerError(
                    None, None, f'nested more than {MAX_YAML_DEPTH} levels deep',
                    self.peek_event().start_mark)  # type: ignore[no-untyped-call]
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        self._count(node)
        return node

    def _count(self, node: Any) -> None:
        """Bound the nodes that a node stands for, its aliased parts expanded."""
        if id(node) in self._sizes:  # an alias: its whole size again
            size = self._sizes[id(node)]
        elif isinstance(node, yaml.MappingNode):
            size = 1 + sum(self._sizes.get(id(k), 1) + self._sizes.get(id(v), 1)
                           for k, v in node.value)
        elif isinstance(node, yaml.SequenceNode):
            size = 1 + sum(self._sizes.get(id(item), 1) for item in node.value)
        else:
            size = 1
        self._sizes[id(node)] = size
        if size > MAX_YAML_NODES:
            raise yaml.composer.ComposerError(
                None, None, f'expands to more than {MAX_YAML_NODES} values (aliases)',
                node.start_mark)

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: set[Any] = set()
            for key_node, _ in node.value:
                if key_node.tag == 'tag:yaml.org,2002:merge':
                    continue
                key = self.construct_object(key_node, deep=True)  # type: ignore[no-untyped-call]
                try:
                    duplicate = key in seen
                    seen.add(key)
                except TypeError:  # unhashable: the constructor below says so
                    continue
                if duplicate:
                    raise yaml.constructor.ConstructorError(
                        None, None, f'the key {key!r} is given twice; keep one',
                        key_node.start_mark)
        return super().construct_mapping(node, deep)


@contextlib.contextmanager
def library_errors(source: str, action: str,
                   error: type[SysidError] = DataFileError) -> Iterator[None]:
    """
    Turn any exception a reading library raises inside the block into one ``error`` line.

    ``source`` names the file ('data file run.mat'), ``action`` what was being done
    ('reading it as MATLAB'). SysidError passes unchanged; MemoryError becomes the line
    too (a header that claims more than memory holds).

    """
    try:
        yield
    except SysidError:
        raise
    except (Exception, RecursionError) as err:  # noqa: BLE001 - the library's, not ours
        raise error(f'{source}: {action} failed: {_one_line(err)}') from err


def _one_line(err: BaseException) -> str:
    if isinstance(err, yaml.MarkedYAMLError) and err.problem:
        mark = err.problem_mark
        where = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        return f'{err.problem}{where}'
    text = ' '.join(str(err).split()) or type(err).__name__
    if len(text) > 300:
        text = text[:297] + '...'
    return text if isinstance(err, (yaml.YAMLError, OSError)) else \
        f'{type(err).__name__}: {text}'


def _size(count: int) -> str:
    for unit, scale in (('GiB', 2**30), ('MiB', 2**20), ('KiB', 2**10)):
        if count >= scale:
            return f'{count / scale:g} {unit}'
    return f'{count} bytes'


def _scalar(value: Any) -> Any:
    """Return a 1x1 array (a MATLAB scalar) as its one element, anything else unchanged."""
    if isinstance(value, np.ndarray) and value.size == 1 and value.dtype.kind in 'biufc':
        return value.reshape(()).item()
    return value


def field_number(source: str, field: str, value: Any, low: float = -math.inf,
                 high: float = math.inf, error: type[SysidError] = DataFileError) -> float:
    """
    Return ``value`` as a finite float in [low, high] (a 1x1 array counts as a scalar).

    Strings, booleans, empty and vector values are refused with ``error`` naming the
    field of ``source``.

    """
    value = _scalar(value)
    if isinstance(value, (bool, np.bool_)) or \
            not isinstance(value, (int, float, np.integer, np.floating)):
        raise error(f'{source}: {field} must be a number; got {_show(value)}')
    try:
        number = float(value)
    except OverflowError as err:  # an int beyond float range
        raise error(f'{source}: {field} must be a finite number; got {_show(value)}') from err
    if not math.isfinite(number):
        raise error(f'{source}: {field} must be a finite number; got {_show(value)}')
    if not low <= number <= high:
        raise error(f'{source}: {field} must be in [{low:g}, {high:g}]; got {number:g}')
    return number


def field_count(source: str, field: str, value: Any, low: int = 0, high: int = 2**62,
                error: type[SysidError] = DataFileError) -> int:
    """Return ``value`` as an int in [low, high] (a whole float counts); ``error`` otherwise."""
    number = field_number(source, field, value, low, high, error)
    if number != int(number):
        raise error(f'{source}: {field} must be a whole number; got {number:g}')
    return int(number)


def field_vector(source: str, field: str, value: Any, size: int | None = None,
                 error: type[SysidError] = DataFileError) -> NDArray[np.float64]:
    """Return ``value`` as a finite 1-D float array (of ``size`` entries when given)."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError) as err:
        raise error(f'{source}: {field} must be a list of numbers; got {_show(value)}') from err
    if isinstance(value, (str, bytes)) or (isinstance(value, np.ndarray) and
                                            value.dtype.kind not in 'biuf'):
        raise error(f'{source}: {field} must be a list of numbers; got {_show(value)}')
    if size is not None and arr.size != size:
        raise error(f'{source}: {field} must have {size} entries; got {arr.size}')
    if not np.isfinite(arr).all():
        raise error(f'{source}: {field} has non-finite entries (NaN or inf)')
    return arr


def field_text(source: str, field: str, value: Any,
               error: type[SysidError] = DataFileError) -> str:
    """Return ``value`` if it is a string (a 1-element array of one counts); ``error`` else."""
    if isinstance(value, np.ndarray) and value.size == 1 and value.dtype.kind in 'US':
        value = value.reshape(()).item()
    if isinstance(value, bytes):
        try:
            value = value.decode('utf-8')
        except UnicodeDecodeError:
            pass
    if not isinstance(value, str):
        raise error(f'{source}: {field} must be text; got {_show(value)}')
    return value


def _show(value: Any) -> str:
    text = repr(value)
    if isinstance(value, np.ndarray):
        text = f'an array of shape {value.shape} ({value.dtype})'
    elif isinstance(value, (list, tuple, dict)) and len(text) > 80:
        text = f'a {type(value).__name__} of {len(value)} entries'
    return text if len(text) <= 80 else text[:77] + '...'
