"""NumPy host functions as named XLA FFI targets, so that executables calling them go into the
persistent compilation cache.

`jax.pure_callback` bakes a Python object into the executable, and JAX refuses to write such an
executable to its persistent cache: every fresh process compiles the GP again. A custom call
by name does not have that problem: the executable names its target, and the target is looked
up when the executable is loaded. `HostCall` registers a NumPy function as such a target through
XLA's typed FFI (`jax.ffi`), with a `ctypes` handler that reads the FFI call frame
(`xla/ffi/api/c_api.h`, API 0.x) and hands the function NumPy views of its argument buffers; it
writes the function's results into the result buffers. The handler answers XLA's metadata
query (the FFI version it was written against) and runs at the execute stage only.

The function runs in the calling process under the GIL, as a `pure_callback` does; its errors
become XLA errors (an `XlaRuntimeError` carrying the Python message).
"""

from __future__ import annotations

import ctypes
import threading
import traceback
from typing import Callable, Sequence

import jax
import numpy as np

FFI_API_VERSION = (0, 1)
"""The XLA FFI API version (major, minor) the handler's structs follow: its first release's
call frame and buffer layout, which later minor versions only extend."""

_METADATA_EXTENSION = 1
_ERROR_INTERNAL = 13
_DTYPES = {12: np.float64, 11: np.float32, 4: np.int32, 5: np.int64}
"""XLA_FFI_DataType codes of the types a host function may take or return."""


class _ExtensionBase(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_size_t), ("type", ctypes.c_int), ("next", ctypes.c_void_p)]


class _ApiVersion(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_size_t), ("extension_start", ctypes.c_void_p),
                ("major_version", ctypes.c_int), ("minor_version", ctypes.c_int)]


class _Metadata(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_size_t), ("api_version", _ApiVersion), ("traits", ctypes.c_uint32),
                ("state_type_id", ctypes.c_int64)]


class _MetadataExtension(ctypes.Structure):
    _fields_ = [("extension_base", _ExtensionBase), ("metadata", ctypes.POINTER(_Metadata))]


class _Buffer(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_size_t), ("extension_start", ctypes.c_void_p), ("dtype", ctypes.c_int),
                ("data", ctypes.c_void_p), ("rank", ctypes.c_int64), ("dims", ctypes.POINTER(ctypes.c_int64))]


class _Values(ctypes.Structure):
    """XLA_FFI_Args and XLA_FFI_Rets: the same layout."""

    _fields_ = [("struct_size", ctypes.c_size_t), ("extension_start", ctypes.c_void_p), ("size", ctypes.c_int64),
                ("types", ctypes.POINTER(ctypes.c_int)), ("values", ctypes.POINTER(ctypes.c_void_p))]


class _Attrs(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_size_t), ("extension_start", ctypes.c_void_p), ("size", ctypes.c_int64),
                ("types", ctypes.c_void_p), ("names", ctypes.c_void_p), ("attrs", ctypes.c_void_p)]


class _CallFrame(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_size_t), ("extension_start", ctypes.POINTER(_ExtensionBase)),
                ("api", ctypes.c_void_p), ("ctx", ctypes.c_void_p), ("stage", ctypes.c_int), ("args", _Values),
                ("rets", _Values), ("attrs", _Attrs), ("future", ctypes.c_void_p)]


class _ErrorCreateArgs(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_size_t), ("extension_start", ctypes.c_void_p),
                ("message", ctypes.c_char_p), ("errc", ctypes.c_int)]


class _ApiHead(ctypes.Structure):
    """The start of XLA_FFI_Api, up to its first function, XLA_FFI_Error_Create."""

    _fields_ = [("struct_size", ctypes.c_size_t), ("extension_start", ctypes.c_void_p), ("api_version", _ApiVersion),
                ("internal_api", ctypes.c_void_p), ("error_create", ctypes.c_void_p)]


_HANDLER = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.POINTER(_CallFrame))
_ERROR_CREATE = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.POINTER(_ErrorCreateArgs))


def _buffer_array(pointer: int) -> np.ndarray:
    """A NumPy view (no copy) of the XLA_FFI_Buffer at `pointer`, row-major as XLA lays it out."""
    buf = _Buffer.from_address(pointer)
    dtype = np.dtype(_DTYPES[buf.dtype])
    shape = tuple(buf.dims[i] for i in range(buf.rank))
    size = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if size == 0:
        return np.empty(shape, dtype)
    raw = (ctypes.c_char * size).from_address(buf.data)
    return np.frombuffer(raw, dtype=dtype).reshape(shape)


def _error(frame: _CallFrame, message: str) -> int:
    api = _ApiHead.from_address(frame.api)
    args = _ErrorCreateArgs(ctypes.sizeof(_ErrorCreateArgs), None, message.encode(), _ERROR_INTERNAL)
    return _ERROR_CREATE(api.error_create)(ctypes.byref(args))


class HostCall:
    """`fn(*arrays) -> tuple of arrays`, callable inside jit as the FFI target `name`.

    `result_shapes(*args)` gives the `jax.ShapeDtypeStruct`s of the results for the traced
    arguments; `vmap_method` is `jax.ffi.ffi_call`'s. The results are copied into XLA's buffers
    with the dtype and shape XLA expects (an error names any mismatch). With `writes_results`,
    `fn(*arrays, *results)` instead fills XLA's result buffers itself (writable NumPy views,
    row-major) and returns nothing: a large result is then computed where it is kept, with no
    copy. The argument views must never be written."""

    _lock = threading.Lock()
    _registered: dict[str, "HostCall"] = {}

    def __init__(self, name: str, fn: Callable[..., Sequence[np.ndarray]],
                 result_shapes: Callable[..., tuple[jax.ShapeDtypeStruct, ...]], vmap_method: str | None = None,
                 writes_results: bool = False) -> None:
        self.name = name
        self.fn = fn
        self.writes_results = writes_results
        self.result_shapes = result_shapes
        self.vmap_method = vmap_method
        self._handler = _HANDLER(self._handle)  # kept alive with the object
        with HostCall._lock:
            if name in HostCall._registered:
                raise ValueError(f"an FFI host call named {name!r} is already registered")
            HostCall._registered[name] = self
        jax.ffi.register_ffi_target(name, jax.ffi.pycapsule(self._handler), platform="cpu")

    def __call__(self, *args: jax.Array) -> tuple[jax.Array, ...]:
        call = jax.ffi.ffi_call(self.name, self.result_shapes(*args), vmap_method=self.vmap_method)
        return call(*args)

    def _handle(self, frame_pointer) -> int | None:
        frame = frame_pointer.contents
        try:
            ext = frame.extension_start
            if ext and ext.contents.type == _METADATA_EXTENSION:
                metadata = ctypes.cast(ext, ctypes.POINTER(_MetadataExtension)).contents.metadata.contents
                metadata.api_version.major_version, metadata.api_version.minor_version = FFI_API_VERSION
                metadata.traits = 0
                return None
            args = [_buffer_array(frame.args.values[i]) for i in range(frame.args.size)]
            outs = [_buffer_array(frame.rets.values[i]) for i in range(frame.rets.size)]
            if self.writes_results:
                self.fn(*args, *outs)
                return None
            results = self.fn(*args)
            if len(results) != len(outs):
                raise ValueError(f"{len(results)} results for {len(outs)} outputs")
            for out, result in zip(outs, results):
                result = np.asarray(result)
                if result.shape != out.shape:
                    raise ValueError(f"a result of shape {result.shape} for an output of {out.shape}")
                out[...] = result
            return None
        except Exception as exc:  # any failure becomes an XLA error, never a crash of the process
            return _error(frame, f"{self.name}: {exc}\n{traceback.format_exc()}")
