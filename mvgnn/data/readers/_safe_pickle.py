"""A restricted unpickler: plain containers and numpy arrays, nothing else.

Why: ``pickle.load`` runs whatever callables a file names, so opening a downloaded
detection file with it can execute arbitrary code. The data files we read (VoxelPose's
detection pickles, object ``.npy`` arrays) only need numpy's array reconstruction and a
``defaultdict``; every other global is refused, which turns a hostile or unexpected file
into a :class:`ReaderError` instead of running it.
"""

from __future__ import annotations

import collections
import io
import pickle

import numpy as np

try:  # numpy >= 2
    import numpy._core.multiarray as _multiarray
except ImportError:  # numpy 1.x
    import numpy.core.multiarray as _multiarray

from mvgnn.data.readers.errors import ReaderError

__all__ = ["safe_load"]

# numpy 1.x pickles name ``numpy.core``; numpy 2 renamed it ``numpy._core`` and warns on the
# old name, so both resolve to the objects of the running numpy without importing it.
_ALLOWED = {
    ("collections", "defaultdict"): collections.defaultdict,
    ("collections", "OrderedDict"): collections.OrderedDict,
    ("builtins", "list"): list,
    ("builtins", "dict"): dict,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
    ("numpy.core.multiarray", "_reconstruct"): _multiarray._reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): _multiarray._reconstruct,
    ("numpy.core.multiarray", "scalar"): _multiarray.scalar,
    ("numpy._core.multiarray", "scalar"): _multiarray.scalar,
}


class _Unpickler(pickle.Unpickler):
    def __init__(self, file, source: str):
        super().__init__(file)
        self._source = source

    def find_class(self, module: str, name: str):
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise ReaderError(
                f"{self._source}: the pickle asks for {module}.{name}, which is not allowed "
                f"(only numpy arrays and plain containers are unpickled, for safety)"
            ) from None


def safe_load(file: io.BufferedIOBase, source: str):
    """Unpickle ``file`` allowing numpy arrays and plain containers only."""
    try:
        return _Unpickler(file, source).load()
    except ReaderError:
        raise
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError,
            IndexError, KeyError, MemoryError) as err:  # fmt: skip
        raise ReaderError(
            f"{source}: not a readable pickle ({type(err).__name__}: {err}); truncated file?"
        ) from None
