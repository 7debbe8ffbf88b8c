"""A restricted, bounded unpickler: plain containers and numpy arrays, nothing else.

Why: ``pickle.load`` runs whatever callables a file names, so opening a downloaded
detection file with it can execute arbitrary code. The data files we read (VoxelPose's
detection pickles, object ``.npy`` arrays) only need numpy's array reconstruction and a
``defaultdict``; every other global is refused, which turns a hostile or unexpected file
into a :class:`ReaderError` instead of running it.

It also bounds what a small file can cost. It runs on :mod:`pickle`'s pure-Python machine
(whose memo is a dict: the C one grows an array to the largest memo index a file names, so
315 bytes asking for index 2**28 take gigabytes), with each opcode counted and the calls it
makes checked before they are made:

* at most :data:`~mvgnn.data.readers._common.MAX_PICKLE_OBJECTS` objects built (one per
  opcode, a copied container's length) and
  :data:`~mvgnn.data.readers._common.MAX_PICKLE_BYTES` of array data (an array's size is
  checked from its shape and dtype before numpy allocates it);
* no string, bytes or frame longer than the file, no memo index past the objects built;
* the result expanded, each shared reference counted at each use (a list doubled 40 times
  through memo references is 80 objects that expand to 2**40), to at most
  ``MAX_PICKLE_OBJECTS`` objects, at most
  :data:`~mvgnn.data.readers._common.MAX_NESTING` levels deep, with no cycle.
"""

from __future__ import annotations

import codecs
import collections
import io
import math
import pickle
import struct

import numpy as np

try:  # numpy >= 2
    import numpy._core.multiarray as _multiarray
except ImportError:  # numpy 1.x
    import numpy.core.multiarray as _multiarray

from mvgnn.data.readers import _common
from mvgnn.data.readers._common import size_text
from mvgnn.data.readers.errors import ReaderError

__all__ = ["safe_load"]

# numpy 1.x pickles name ``numpy.core``; numpy 2 renamed it ``numpy._core`` and warns on the
# old name, so both resolve to the objects of the running numpy without importing it.
_ALLOWED = {
    ("collections", "defaultdict"): collections.defaultdict,
    ("collections", "OrderedDict"): collections.OrderedDict,
    ("builtins", "list"): list,
    ("builtins", "dict"): dict,
    # Protocols 0-2 (and Python 2) name the builtins ``__builtin__`` and write bytes as
    # ``_codecs.encode(text, "latin1")``.
    ("__builtin__", "list"): list,
    ("__builtin__", "dict"): dict,
    ("_codecs", "encode"): codecs.encode,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
    ("numpy.core.multiarray", "_reconstruct"): _multiarray._reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): _multiarray._reconstruct,
    ("numpy.core.multiarray", "scalar"): _multiarray.scalar,
    ("numpy._core.multiarray", "scalar"): _multiarray.scalar,
}
_CONTAINERS = (list, dict, collections.OrderedDict, collections.defaultdict)


class _Refused(Exception):
    """A fault found by the checks (the message without the file)."""


def _array_bytes(shape, dtype) -> int:
    """Bytes of an array of ``shape`` and ``dtype`` (objects the pickle gave), checked."""
    if isinstance(shape, int) and not isinstance(shape, bool):
        shape = (shape,)
    if not isinstance(shape, tuple) or not all(
        isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape
    ):
        raise _Refused(f"an array shape {shape!r:.60}, expected a tuple of sizes")
    return math.prod(shape) * np.dtype(dtype).itemsize


def _name(obj) -> str:
    """``numpy.ndarray`` for a class or function, the type's name for anything else."""
    if isinstance(obj, type) or callable(obj):
        return f"{getattr(obj, '__module__', '?')}.{getattr(obj, '__qualname__', '?')}"
    return f"a {type(obj).__name__}"


class _Unpickler(pickle._Unpickler):
    """:mod:`pickle`'s pure-Python unpickler with the checks of the module docstring."""

    def __init__(self, file, source: str, size: int):
        super().__init__(file)
        self._source = source
        self._size = size
        self._objects = 0
        self._bytes = 0
        self._max_objects = _common.MAX_PICKLE_OBJECTS  # read once: checked at every opcode

    # --- budget -------------------------------------------------------------------------------
    def _charge(self, objects: int = 0, nbytes: int = 0) -> None:
        self._objects += objects
        self._bytes += nbytes
        if self._objects > self._max_objects:
            raise _Refused(
                f"builds more than {_common.MAX_PICKLE_OBJECTS:,} objects (the limit, "
                "MAX_PICKLE_OBJECTS in mvgnn.data.readers._common)"
            )
        if self._bytes > _common.MAX_PICKLE_BYTES:
            raise _Refused(
                f"builds more than {size_text(_common.MAX_PICKLE_BYTES)} of array data (the "
                "limit, MAX_PICKLE_BYTES in mvgnn.data.readers._common)"
            )

    def _length(self, code: str, length: int) -> int:
        if length > self._size:
            raise _Refused(
                f"not a readable pickle (a {code} of {size_text(length)} in a file of "
                f"{size_text(self._size)}); truncated file?"
            )
        return length

    def find_class(self, module: str, name: str):
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise _Refused(
                f"the pickle asks for {module}.{name}, which is not allowed (only numpy arrays "
                "and plain containers are unpickled, for safety)"
            ) from None

    # --- calls --------------------------------------------------------------------------------
    def _checked_call(self, func, args: tuple):
        """``func(*args)`` for the allowed callables, their cost charged first."""
        if not isinstance(args, tuple):
            raise _Refused(f"call arguments {type(args).__name__}, expected a tuple")
        if func is _multiarray._reconstruct:
            if len(args) != 3 or args[0] is not np.ndarray:
                raise _Refused("_reconstruct(...) not as numpy pickles an array")
            self._charge(nbytes=_array_bytes(args[1], args[2]))
        elif func is _multiarray.scalar:
            if not args or not isinstance(args[0], np.dtype):
                raise _Refused("scalar(...) not as numpy pickles a scalar")
            self._charge(nbytes=args[0].itemsize)
        elif func is codecs.encode:
            if not (len(args) == 2 and isinstance(args[0], str) and args[1] == "latin1"):
                raise _Refused("_codecs.encode(...) not as a pickle writes bytes")
        elif func is np.dtype:
            if not args or not isinstance(args[0], str | np.dtype):
                raise _Refused("dtype(...) not as numpy pickles a dtype")
        elif func in _CONTAINERS:
            content = args
            if func is collections.defaultdict and args:
                if args[0] is not None and args[0] not in _CONTAINERS:
                    raise _Refused("a defaultdict whose default is not a plain container")
                content = args[1:]
            if len(content) > 1 or not all(isinstance(c, list | tuple | dict) for c in content):
                raise _Refused(f"{func.__name__}(...) of other than one list, tuple or dict")
            self._charge(objects=sum(len(c) for c in content))
        else:
            raise _Refused(f"the pickle calls {_name(func)}, which is not allowed")
        return func(*args)

    def load_reduce(self):
        stack = self.stack
        args = stack.pop()
        stack[-1] = self._checked_call(stack[-1], args)

    def load_newobj(self):
        args = self.stack.pop()
        cls = self.stack.pop()
        if cls not in _CONTAINERS or not isinstance(args, tuple):
            raise _Refused(f"the pickle builds a {_name(cls)} with __new__, not allowed")
        self.append(cls.__new__(cls))

    def load_newobj_ex(self):
        kwargs = self.stack.pop()
        args = self.stack.pop()
        self.stack.append(args)
        if kwargs:
            raise _Refused("the pickle builds an object with keyword arguments, not allowed")
        self.load_newobj()

    def load_inst_or_obj(self):
        raise _Refused("the pickle instantiates a class (INST / OBJ), not allowed")

    def load_build(self):
        state = self.stack.pop()
        inst = self.stack[-1]
        if isinstance(inst, np.ndarray):
            if not (isinstance(state, tuple) and len(state) in (4, 5)):
                raise _Refused("an array state not as numpy pickles it")
            self._charge(nbytes=_array_bytes(state[-4], state[-3]))
        elif not isinstance(inst, np.dtype):
            raise _Refused(f"the pickle sets the state of a {type(inst).__name__}, not allowed")
        inst.__setstate__(state)

    def load_long_binput(self):
        (index,) = struct.unpack("<I", self.read(4))
        self._memo_put(index)

    def load_put(self):
        self._memo_put(int(self.readline()[:-1]))

    def _memo_put(self, index: int) -> None:
        # A pickler numbers what it memoises 0, 1, 2, ...: an index past the objects built
        # is no pickle's (the C unpickler would grow its memo array to it: 2**28 -> GBs).
        if not 0 <= index < self._objects:
            raise _Refused(
                f"a memo index {index:,} past the {self._objects:,} objects built so far (a "
                "memo bomb or not a pickle)"
            )
        self.memo[index] = self.stack[-1]

    def load_frame(self):
        (length,) = struct.unpack("<Q", self.read(8))
        self._unframer.load_frame(self._length("FRAME", length))


def _sized(code: str, fmt: str, build):
    """The loader of opcode ``code``: a length (``struct`` ``fmt``), then that many bytes
    (no more than the file holds: pure-Python ``BYTEARRAY8`` allocates the length first)."""

    def load(self: _Unpickler):
        (length,) = struct.unpack(fmt, self.read(struct.calcsize(fmt)))
        data = self.read(self._length(code, length))
        if len(data) < length:
            raise _Refused(f"not a readable pickle (a {code} cut short); truncated file?")
        self.append(build(data))

    return load


def _text(data: bytes) -> str:
    return str(data, "utf-8", "surrogatepass")


def _counted(function):
    def step(self):
        self._objects += 1
        if self._objects > self._max_objects:
            self._charge()  # raises
        function(self)

    return step


_OVERRIDES = {
    pickle.REDUCE: _Unpickler.load_reduce,
    pickle.NEWOBJ: _Unpickler.load_newobj,
    pickle.NEWOBJ_EX: _Unpickler.load_newobj_ex,
    pickle.INST: _Unpickler.load_inst_or_obj,
    pickle.OBJ: _Unpickler.load_inst_or_obj,
    pickle.BUILD: _Unpickler.load_build,
    pickle.BINBYTES8: _sized("BINBYTES8", "<Q", bytes),
    pickle.BINUNICODE8: _sized("BINUNICODE8", "<Q", _text),
    pickle.BYTEARRAY8: _sized("BYTEARRAY8", "<Q", bytearray),
    pickle.BINBYTES: _sized("BINBYTES", "<I", bytes),
    pickle.BINUNICODE: _sized("BINUNICODE", "<I", _text),
    pickle.FRAME: _Unpickler.load_frame,
    pickle.LONG_BINPUT: _Unpickler.load_long_binput,
    pickle.PUT: _Unpickler.load_put,
}
_Unpickler.dispatch = {
    code: _counted(_OVERRIDES.get(bytes([code]), function))
    for code, function in pickle._Unpickler.dispatch.items()
}


def _check_expansion(root) -> None:
    """Raise :class:`_Refused` if ``root`` expanded (each shared reference counted at each
    use) holds more than ``MAX_PICKLE_OBJECTS`` objects, nests deeper than ``MAX_NESTING``
    or holds itself. Each distinct object is visited once (sizes of shared parts memoised)."""
    limit, deepest = _common.MAX_PICKLE_OBJECTS, _common.MAX_NESTING
    done: dict[int, tuple[int, int]] = {}  # id -> (expanded size, depth)
    open_ids: set[int] = set()  # entered, children not done: the current path

    def children(obj):
        if isinstance(obj, dict):
            return [*obj.keys(), *obj.values()]
        if isinstance(obj, list | tuple | set | frozenset):
            return list(obj) if isinstance(obj, set | frozenset) else obj
        if isinstance(obj, np.ndarray) and obj.dtype.hasobject:
            return obj.ravel().tolist()
        return ()

    stack = [(root, False)]
    while stack:
        obj, finishing = stack.pop()
        key = id(obj)
        if finishing:
            inner = [done[id(c)] for c in children(obj)]
            size = 1 + sum(s for s, _ in inner)
            depth = 1 + max((d for _, d in inner), default=0)
            open_ids.discard(key)
            done[key] = (size, depth)
            if size > limit:
                raise _Refused(
                    f"expands to more than {limit:,} objects through shared references (the "
                    "limit, MAX_PICKLE_OBJECTS in mvgnn.data.readers._common)"
                )
            if depth > deepest:
                raise _Refused(
                    f"nested more than {deepest} levels deep (the limit, MAX_NESTING in "
                    "mvgnn.data.readers._common)"
                )
            continue
        if key in done:
            continue
        if key in open_ids:
            raise _Refused("holds itself (a circular reference)")
        inner = children(obj)
        if not len(inner):
            done[key] = (1, 1)
            continue
        open_ids.add(key)
        stack.append((obj, True))
        stack.extend((c, False) for c in inner if id(c) not in done)


def safe_load(file: io.BufferedIOBase, source: str):
    """Unpickle ``file`` (a seekable binary file, read from where it stands) allowing numpy
    arrays and plain containers only, within the bounds of the module docstring."""
    try:
        start = file.tell()
        size = file.seek(0, io.SEEK_END) - start
        file.seek(start)
        value = _Unpickler(file, source, size).load()
        _check_expansion(value)
        return value
    except _Refused as err:
        raise ReaderError(f"{source}: {err}") from None
    except (
        pickle.UnpicklingError,
        EOFError,
        ValueError,
        TypeError,
        AttributeError,
        IndexError,
        KeyError,
        MemoryError,
        struct.error,
        RecursionError,
    ) as err:
        raise ReaderError(
            f"{source}: not a readable pickle ({type(err).__name__}: {err}); truncated file?"
        ) from None
