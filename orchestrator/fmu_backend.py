"""The FMU backend: each component an FMI 2.0 co-simulation FMU run through fmpy.

:class:`FmuComponent` is the master's adapter for one FMU.  Every FMI call
goes through :meth:`FmuComponent._call`, the one place that checks statuses:
a status worse than fmi2Warning raises :class:`~orchestrator.master.ComponentError`
carrying the messages the FMU logged.  Values move through preallocated ctypes
arrays and fmpy's raw ``fmi2GetReal``/``fmi2SetReal`` function pointers (the
fast path: no per-call array allocation).

Reading, checking and unpacking the FMU files (:func:`open_fmu`, :func:`extract_fmu`,
:func:`open_extracted`, :func:`check_interface`) live in :mod:`orchestrator.fmu_files`; they are
named here too.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import Any

import numpy as np

from sains.errors import SainsInputError

from .fmu_files import (
    DESCRIPTION_NAME,
    UNZIP_ROOT,
    _unzip_root,
    check_interface,
    extract_fmu,
    open_extracted,
    open_fmu,
)
from .master import ComponentError

__all__ = [
    "DESCRIPTION_NAME",
    "UNZIP_ROOT",
    "FmuComponent",
    "_unzip_root",
    "check_interface",
    "extract_fmu",
    "open_extracted",
    "open_fmu",
]

#: an FMI function returning fmi2Status, called without argtypes (see FmuComponent._raw_functions), releasing
#: the interpreter's lock during the call (as ctypes does) or keeping it
_BARE = ctypes.CFUNCTYPE(ctypes.c_int)
_BARE_KEEPING_LOCK = ctypes.PYFUNCTYPE(ctypes.c_int)
_DO_STEP_ARGS = (ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)

_TYPES = {"r": (ctypes.c_double, "fmi2GetReal", "fmi2SetReal"),
          "i": (ctypes.c_int, "fmi2GetInteger", "fmi2SetInteger"),
          "b": (ctypes.c_int, "fmi2GetBoolean", "fmi2SetBoolean")}


@functools.cache  # one class a process, made at the first use (fmpy is imported then)
def _slave_class():
    """fmpy's FMU2Slave, reading the ctypes signatures of the FMI 2 functions from fmpy once per process.

    fmpy derives every function's argument and result types from the annotations of its own methods
    (``inspect.signature`` of 34 methods) for each FMU it loads: 1.3 ms of the 1.7 ms an FMU's load
    took, measured, the same every time.  The first FMU loads as fmpy does; the others get the types it
    derived, set on their own library's functions, as fmpy sets them."""
    from fmpy.fmi2 import FMU2Slave

    class FMU2SlaveTyped(FMU2Slave):  # fmpy picks the fmi2 functions by the class name's "FMU2"
        signatures: dict = {}  # FMI function name -> (argnames, argtypes, restype), as fmpy derived them

        def _loadFunctions(self) -> None:
            known = FMU2SlaveTyped.signatures
            if not known:
                super()._loadFunctions()
                known.update({n: (f.argnames, f.argtypes, f.restype) for n, f in self._functions.items()})
                return
            for n, (argnames, argtypes, restype) in known.items():
                f = getattr(self.dll, n)
                f.argnames, f.argtypes, f.restype = argnames, argtypes, restype
                self._functions[n] = f

    return FMU2SlaveTyped


class FmuComponent:
    """One FMU instance driven by the master."""

    backend = "fmu"

    def __init__(self, name: str, fmu_path: Path, unzip_root: Path | None = None):
        try:  # the host's pythonfmu first: else the FMU's bundled copy (no binaries) is imported, and a later
            import pythonfmu  # noqa: F401  # build in this process (fmus.build) made FMUs without binaries
        except ImportError:
            pass

        self.name = name
        self.path = Path(fmu_path)
        self.md, unzip = open_extracted(self.path, unzip_root)
        self.messages: list[tuple[int, str]] = []
        self.vars = {v.name: v for v in self.md.modelVariables}
        try:
            self.fmu = _slave_class()(guid=self.md.guid, unzipDirectory=str(unzip),
                                      modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        except Exception as exc:  # noqa: BLE001 - fmpy: "Cannot find shared library", OSError of a bad .so
            raise SainsInputError(f"components.{name}", str(self.path), "has a binary that cannot be loaded "
                                  f"({' '.join(str(exc).split())[:200]})") from None
        #: (kind, references) -> their read and write functions (_calls)
        self._cache: dict[tuple, tuple] = {}
        #: the same entries by the identity of the caller's array of references (kept with them)
        self._by_id: dict[tuple, tuple] = {}
        self._instantiate()
        self._comp = ctypes.c_void_p(self.fmu.component)  # the instance, as the gets and sets pass it
        self._raw = self._raw_functions()

    def _raw_functions(self) -> dict:
        """The FMU's own fmi2Get*/Set*/DoStep entry points (no fmpy wrapper: the status is checked by the
        caller).  The gets and sets take no argument conversions: their callers pass ctypes objects of the
        right types (the component as ``self._comp``, arrays, a ``c_size_t`` count)."""
        dll = self.fmu.dll
        # this project's FMUs (their binary is the shim of fmus/shim): Python code in this process, which takes
        # the interpreter's lock on every call that reaches it, and the shim's direct gets and sets, which need
        # none; their calls keep the lock (no release and take-back per call). Any other FMU's calls release it.
        python_fmu = hasattr(dll, "sains_shim_direct")
        bare_type = _BARE_KEEPING_LOCK if python_fmu else _BARE
        out = {}
        for name in ("fmi2GetReal", "fmi2SetReal", "fmi2GetInteger", "fmi2SetInteger", "fmi2GetBoolean",
                     "fmi2SetBoolean"):
            fn = bare_type(ctypes.cast(getattr(dll, name), ctypes.c_void_p).value)
            fn.argtypes = None  # ctypes passes the objects as they are
            out[name] = fn
        fn = dll.fmi2DoStep
        fn.argtypes = list(_DO_STEP_ARGS)
        fn.restype = ctypes.c_int
        if python_fmu:
            fn = ctypes.PYFUNCTYPE(ctypes.c_int, *_DO_STEP_ARGS)(ctypes.cast(fn, ctypes.c_void_p).value)
        out["fmi2DoStep"] = fn
        return out

    def _instantiate(self) -> None:
        from fmpy.fmi2 import (
            calloc,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
            free,
        )

        def logger(env, instance, status, category, message):
            text = message.decode(errors="replace") if message else ""
            self.messages.append((int(status), text))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = cb  # keep the ctypes callbacks alive
        try:
            self.fmu.instantiate(loggingOn=True, callbacks=cb)
        except Exception as exc:  # noqa: BLE001
            raise ComponentError(self.name, f"cannot instantiate {self.path}: {exc}") from None

    # -- the one place that checks FMI statuses ------------------------------------------------
    def _call(self, what: str, fn, *args):
        n0 = len(self.messages)
        try:
            status = fn(*args)
        except Exception as exc:  # fmpy raises FMICallException on status > warning
            status = getattr(exc, "status", 3)
        return self._check(what, status, n0)

    def _check(self, what: str, status, n0: int):
        """Raise ComponentError, with the FMU's own message, for any status worse than fmi2Warning."""
        if isinstance(status, int) and status > 1:
            logged = [m for s, m in self.messages[n0:] if s >= 2] or [m for _, m in self.messages[n0:]]
            names = {2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal"}
            # the first error logged is the cause (pythonfmu adds its own "Fatal py exception" line after it)
            text = logged[0] if logged else f"{what} returned {names.get(status, status)}"
            raise ComponentError(self.name, text)
        return status

    # -- adapter interface ---------------------------------------------------------------------
    def ref(self, scalar_name: str) -> tuple[str, int]:
        v = self.vars.get(scalar_name)
        if v is None:
            raise SainsInputError(f"{self.name} variable", scalar_name, f"is not a variable of {self.path.name}")
        kind = {"Real": "r", "Integer": "i", "Boolean": "b", "String": "s"}.get(v.type, "?")
        return kind, v.valueReference

    def set_parameter(self, name: str, value: Any) -> None:
        kind, vr = self.ref(name)
        if kind == "s":
            self._call(f"fmi2SetString {name}", self.fmu.fmi2SetString, self.fmu.component,
                       (ctypes.c_uint * 1)(vr), 1, (ctypes.c_char_p * 1)(str(value).encode()))
        else:
            self.set(kind, np.array([vr]), np.array([value]))

    def set_parameters(self, items) -> None:
        """:meth:`set_parameter` of several (name, value) pairs: one fmi2Set call per type, in their order
        (an FMU checks its parameters at initialisation, not as they are set)."""
        by_kind: dict[str, tuple[list, list]] = {}
        for name, value in items:
            kind, vr = self.ref(name)
            if kind == "s":
                self.set_parameter(name, value)
                continue
            refs, vals = by_kind.setdefault(kind, ([], []))
            refs.append(vr)
            vals.append(value)
        for kind, (refs, vals) in by_kind.items():
            ctype, _, setter = _TYPES[kind]
            n = len(refs)
            buf = (ctype * n)(*[(float(v) if kind == "r" else int(v)) for v in vals])
            n0 = len(self.messages)
            status = self._raw[setter](self._comp, (ctypes.c_uint * n)(*refs), ctypes.c_size_t(n), buf)
            if status > 1:
                self._check("fmi2Set of the parameters", status, n0)

    def initialize(self, t0_s: float) -> None:
        f = self.fmu
        self._call("fmi2SetupExperiment", f.fmi2SetupExperiment, f.component, 0, 0.0, t0_s, 0, 0.0)
        self._call("fmi2EnterInitializationMode", f.fmi2EnterInitializationMode, f.component)
        self._call("fmi2ExitInitializationMode", f.fmi2ExitInitializationMode, f.component)

    def _calls(self, kind: str, refs: np.ndarray) -> tuple:
        """The get and the set of ``(kind, refs)`` as two functions, ``read()`` and ``write(values)``, made
        once per distinct references: their arrays, count and FMI function are bound, so a call does the
        FMI call, its status check and the copy of the values."""
        last = self._by_id.get((kind, id(refs)))
        if last is not None and last[0] is refs:  # the master's arrays of references persist: one look-up
            return last[1]
        key = (kind, refs.tobytes())
        hit = self._cache.get(key)
        if hit is None:
            ctype, getter, setter = _TYPES[kind]
            n = len(refs)
            vr = (ctypes.c_uint * n)(*[int(r) for r in refs])
            buf = (ctype * n)()
            view = np.frombuffer(buf, dtype=np.float64 if kind == "r" else np.int32)
            get, put = self._raw[getter], self._raw[setter]
            comp, count, messages, check = self._comp, ctypes.c_size_t(n), self.messages, self._check

            def read() -> np.ndarray:
                n0 = len(messages)
                status = get(comp, vr, count, buf)
                if status > 1:
                    check("fmi2Get", status, n0)
                return view.copy()

            def write(values) -> None:
                view[:] = values
                n0 = len(messages)
                status = put(comp, vr, count, buf)
                if status > 1:
                    check("fmi2Set", status, n0)

            hit = self._cache[key] = (read, write)
        if len(self._by_id) >= 256:  # a caller that makes its arrays afresh: keep the table bounded
            self._by_id.clear()
        self._by_id[(kind, id(refs))] = (refs, hit)  # keeps refs alive, so its id is not reused
        return hit

    def get(self, kind: str, refs: np.ndarray) -> np.ndarray:
        return self._calls(kind, refs)[0]()

    def set(self, kind: str, refs: np.ndarray, values: np.ndarray) -> None:
        self._calls(kind, refs)[1](values)

    def reader(self, kind: str, refs: np.ndarray):
        """:meth:`get` of ``(kind, refs)`` as a function of no arguments (the master's fetch of the same
        values every step: no look-up of the references)."""
        if type(self).get is not FmuComponent.get:  # a subclass's own get is what it reads with
            return functools.partial(self.get, kind, refs)
        return self._calls(kind, refs)[0]

    def writer(self, kind: str, refs: np.ndarray):
        """:meth:`set` of ``(kind, refs)`` as a function of the values (see :meth:`reader`)."""
        if type(self).set is not FmuComponent.set:
            return functools.partial(self.set, kind, refs)
        return self._calls(kind, refs)[1]

    def do_step(self, t_s: float, dt_s: float) -> None:
        n0 = len(self.messages)
        status = self._raw["fmi2DoStep"](self.fmu.component, t_s, dt_s, 1)
        if status > 1:
            self._check(f"fmi2DoStep at t={t_s:g}", status, n0)

    def get_state(self) -> bytes:
        f = self.fmu
        state = ctypes.c_void_p()
        self._call("fmi2GetFMUstate", f.fmi2GetFMUstate, f.component, ctypes.byref(state))
        size = ctypes.c_size_t()
        self._call("fmi2SerializedFMUstateSize", f.fmi2SerializedFMUstateSize, f.component, state,
                   ctypes.byref(size))
        buf = (ctypes.c_char * size.value)()
        self._call("fmi2SerializeFMUstate", f.fmi2SerializeFMUstate, f.component, state, buf, size)
        self._call("fmi2FreeFMUstate", f.fmi2FreeFMUstate, f.component, ctypes.byref(state))
        return bytes(buf)

    def set_state(self, blob: bytes) -> None:
        f = self.fmu
        state = ctypes.c_void_p()
        buf = (ctypes.c_char * len(blob)).from_buffer_copy(blob)
        self._call("fmi2DeSerializeFMUstate", f.fmi2DeSerializeFMUstate, f.component, buf, len(blob),
                   ctypes.byref(state))
        self._call("fmi2SetFMUstate", f.fmi2SetFMUstate, f.component, state)
        self._call("fmi2FreeFMUstate", f.fmi2FreeFMUstate, f.component, ctypes.byref(state))

    def terminate(self) -> None:
        try:
            self.fmu.fmi2Terminate(self.fmu.component)
        except Exception:  # noqa: BLE001 - an instance in error may refuse to terminate
            pass
        try:
            self.fmu.freeInstance()
        except Exception:  # noqa: BLE001
            pass
