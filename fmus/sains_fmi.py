"""The FMI 2.0 co-simulation shell around a sains block (pythonfmu).

Every FMU in ``fmus/`` is a subclass of :class:`SainsSlave` that names its
block class; everything else is derived from the block's declared ports:

* one ScalarVariable per scalar, with its description, causality,
  variability (parameters ``fixed``/``tunable``; Integer/Boolean outputs
  ``discrete``), start value and unit (``UnitDefinitions`` written by
  :meth:`SainsSlave.to_xml`, which pythonfmu cannot do itself);
* a complete ``ModelStructure``: ``Outputs`` (no direct feedthrough: outputs
  change only in ``doStep``) and ``InitialUnknowns``;
* vectorised ``get_*``/``set_*`` over the block's stores (pythonfmu's
  per-variable getters are a third of its call overhead), and the stores handed
  to the C shim at instantiation, which then serves the gets and sets of Reals,
  Integers and Booleans itself (:meth:`SainsSlave._attach_to_shim`; parameters,
  bad references and Strings still come here), and a step function the shim
  calls for ``fmi2DoStep`` in place of pythonfmu's (:meth:`SainsSlave._step_direct`;
  a failed step still goes to pythonfmu, which reports it);
* the whole block state (stores, random generators, covariance) in
  ``fmi2GetFMUstate``/``fmi2SerializeFMUstate``, serialized by :mod:`sains.state_codec`
  (JSON and npz, versioned and checksummed: a state from elsewhere cannot run code).

Errors: a bad parameter or a model failure is logged with
``Fmi2Status.error`` and a message naming the variable, then raised.  pythonfmu
0.7 turns any Python exception into fmi2Fatal; the FMU's exported functions
are a small C shim (``fmus/shim``) in front of pythonfmu's library that
reports it as fmi2Error instead, so a host can free the instance and go on.

This module is bundled into each FMU's ``resources`` beside the ``sains``
package, both under the build's tagged names (``sains_fmi_<tag>``,
``sains_<tag>``: see ``fmus/build.py``), so that every FMU runs the code it
carries; it is not part of ``sains`` itself (the science core has no FMI code).
Its absolute imports of ``sains`` are rewritten at build time: write them as
``import sains`` or ``from sains.x import y``.
"""

from __future__ import annotations

import ctypes
import functools
import traceback
import xml.etree.ElementTree as ET

import numpy as np
from pythonfmu import Boolean, Fmi2Slave, Integer, Real, String
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability

import sains
from sains import state_codec
from sains.errors import SainsInputError
from sains.si_units import base_unit

__all__ = ["SainsSlave"]

# pythonfmu 0.7's fmi2Instantiate evaluates its class finder in the slave module's
# globals and then releases one reference to that dict it does not own (measured:
# the refcount of the module's __dict__ falls by exactly one per instantiation).  A
# slave module without functions of its own holds a single reference, so the second
# instance in a process crashed the host (segfault in _PyEval_BuiltinsFromGlobals).
# Compensate: a few references when the slave class is created, and one more per
# instantiation (taken in __init__, after pythonfmu's release).
_GLOBALS_REFS: list = []

# pythonfmu 0.7 also releases, on every Python exception that escapes a method it calls
# (PySlaveInstance::handle_py_exception -> cleanPyObject), its references to the slave
# instance, its class and its log queue without clearing them; fmi2FreeInstance releases
# them again.  The objects were freed under the host's feet and a later call on the
# instance (fmi2Terminate, fmi2FreeInstance, a second failing fmi2DoStep) crashed the host
# (measured: segfault after any fmi2Error).  Compensate exactly: each entry point that lets
# an exception escape first takes one reference to each of the three, owned by nobody, for
# pythonfmu to drop.
_Py_IncRef = ctypes.pythonapi.Py_IncRef
_Py_IncRef.argtypes = [ctypes.py_object]
_Py_IncRef.restype = None


def _compensated(method):
    """Wrap an entry point called by pythonfmu: see the note above ``_compensated``."""
    @functools.wraps(method)
    def entry(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except BaseException:
            for obj in (self, type(self), self.log_queue):
                _Py_IncRef(obj)
            raise
    return entry


#: the instance methods pythonfmu 0.7 calls (the state (de)serializers are static: they never raise)
_ENTRY_POINTS = ("setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step",
                 "terminate", "get_real", "set_real", "get_integer", "set_integer", "get_boolean", "set_boolean",
                 "get_string", "set_string", "_get_fmu_state", "_set_fmu_state")


class _UnreadableState:
    """What ``_fmu_state_from_bytes`` returns for bytes it cannot read (reported by ``_set_fmu_state``)."""

    def __init__(self, reason: str):
        self.reason = reason

_VAR = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_CAUS = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input, "output": Fmi2Causality.output}
_VARI = {"fixed": Fmi2Variability.fixed, "tunable": Fmi2Variability.tunable,
         "continuous": Fmi2Variability.continuous, "discrete": Fmi2Variability.discrete}


class SainsSlave(Fmi2Slave):
    """FMI shell of one sains block; subclasses set ``block_class``."""

    block_class = None
    author = "sains developers"
    license = "MIT"
    version = sains.__version__

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        import sys
        module = sys.modules.get(cls.__module__)
        if module is not None:
            _GLOBALS_REFS.extend([module.__dict__] * 4)

    def __init__(self, **kwargs):
        import sys
        module = sys.modules.get(type(self).__module__)
        if module is not None:
            _GLOBALS_REFS.append(module.__dict__)  # see _GLOBALS_REFS
        super().__init__(**kwargs)
        cls = type(self).block_class
        self.block = cls(self.instance_name)
        self.description = cls.DESCRIPTION
        self.start_time_s = 0.0
        self.failed: str | None = None
        scalars = cls.scalars()
        self._scalars = scalars  # value reference k is scalars[k] (the order _register_variables gives)
        kinds, slots, fixed, tunable = [], [], [], []
        for sc in scalars:
            p = sc.port
            kinds.append("b" if p.type == "Boolean" else sc.kind)
            slots.append(sc.slot)
            fixed.append(p.causality == "parameter" and p.fmi_variability == "fixed")
            tunable.append(p.causality == "parameter" and p.fmi_variability == "tunable")
        self._slot = np.array(slots, dtype=np.int64)
        self._kind = np.array(kinds, dtype="<U1")
        self._fixed = np.array(fixed, dtype=bool)
        self._tunable = np.array(tunable, dtype=bool)
        self._vr_cache: dict = {}
        self._attach_to_shim(kinds, fixed, tunable)

    def _register_variables(self) -> None:
        """pythonfmu's ScalarVariables, one per scalar, value reference k for scalars[k]: what its
        model description is written from (:meth:`to_xml`, at the build).  A running FMU does not need
        them (every get, set and state call is this shell's own), so an instance makes them only
        when its description is asked for: 1200 objects fewer at a system's start."""
        for vr, sc in enumerate(self._scalars):
            p = sc.port
            store = self.block.r if sc.kind == "r" else self.block.i if sc.kind == "i" else None
            if sc.kind == "s":
                getter = (lambda s=sc.slot: self.block.s[s])
                setter = (lambda v, s=sc.slot: self.block.s.__setitem__(s, v))
            elif p.type == "Boolean":
                getter = (lambda st=store, s=sc.slot: bool(st[s]))
                setter = (lambda v, st=store, s=sc.slot: st.__setitem__(s, int(bool(v))))
            else:
                getter = (lambda st=store, s=sc.slot: st[s])
                setter = (lambda v, st=store, s=sc.slot: st.__setitem__(s, v))
            kw = dict(causality=_CAUS[p.causality], variability=_VARI[p.fmi_variability],
                      description=p.description, getter=getter, setter=setter)
            if p.causality == "parameter":
                kw["initial"] = Fmi2Initial.exact
            var = _VAR[p.type](sc.name, **kw)
            self.register_variable(var, nested=False)
            assert var.value_reference == vr

    def _attach_to_shim(self, kinds: list[str], fixed: list[bool], tunable: list[bool]) -> bool:
        """Hand the block's stores to the FMU's C shim, which then serves fmi2Get/Set of Reals,
        Integers and Booleans itself (see "Direct access" in ``fmus/shim``): the same copies as
        :meth:`get_real` and friends, without pythonfmu's conversion of every value to a Python
        object.  False, and every call comes here as before, when the FMU's binary is not this
        project's Linux shim or is not the one instantiating this slave."""
        import os
        import sys
        if not sys.platform.startswith("linux") or not self.resources:
            return False
        path = os.path.join(self.resources, os.pardir, "binaries", "linux64", type(self).__name__ + ".so")
        if not os.path.isfile(path):
            return False
        import _ctypes
        try:
            lib = ctypes.CDLL(path)  # the library the host loaded: dlopen finds it by its file
        except OSError:
            return False
        try:
            attach = getattr(lib, "sains_shim_attach", None)
            if attach is None:
                return False
            attach.restype = ctypes.c_int
            attach.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t,
                               ctypes.c_char_p, ctypes.c_char_p, ctypes.c_void_p]
            r, i = self.block.r, self.block.i
            if r.dtype != np.float64 or i.dtype != np.int64 or not (r.flags.c_contiguous and i.flags.c_contiguous):
                return False
            # kept with the slave: the shim reads and writes these arrays until the instance is freed
            self._direct_stores = (r, i)
            kind = "".join(k if k in "rib" else "-" for k in kinds).encode()
            plain = bytes(0 if (f or t) else 1 for f, t in zip(fixed, tunable))
            slot = self._slot  # int64, contiguous (made so above)
            if not attach(r.ctypes.data, r.size, i.ctypes.data, i.size, len(self._slot), kind, plain,
                          slot.ctypes.data):
                return False
            attach_step = getattr(lib, "sains_shim_attach_step", None)
            if attach_step is not None:  # the shim makes the steps too ("Direct steps" in fmus/shim)
                attach_step.restype = ctypes.c_int
                attach_step.argtypes = [ctypes.py_object]
                self._direct_step = self._step_direct  # kept: the shim calls this object while the slave lives
                attach_step(self._direct_step)
            return True
        finally:
            _ctypes.dlclose(lib._handle)  # give back the reference CDLL took: the host owns the library

    # -- errors -----------------------------------------------------------------------------
    def _fail(self, where: str, exc: BaseException) -> None:
        if isinstance(exc, SainsInputError):
            msg = str(exc)
        else:
            msg = f"{type(exc).__name__}: {exc} ({traceback.format_exc(limit=3).splitlines()[-2].strip()})"
        self.failed = f"{self.instance_name}: {where}: {msg}"
        self.log(self.failed, Fmi2Status.error)

    def _check_vrs(self, vrs, kind: str) -> tuple[np.ndarray, np.ndarray, bool, bool]:
        """Value references -> (indices, store slots, any fixed parameter, any tunable one), checked and
        derived once per distinct request (cached: the master repeats the same requests every step)."""
        key = (kind, tuple(vrs))
        hit = self._vr_cache.get(key)
        if hit is not None:
            return hit
        idx = np.asarray(vrs, dtype=np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= len(self._slot) or np.any(self._kind[idx] != kind)):
            bad = [int(v) for v in idx if v < 0 or v >= len(self._slot) or self._kind[v] != kind]
            raise TypeError(f"value references {bad} are not {kind}-type variables of {self.instance_name}")
        hit = (idx, self._slot[idx], bool(self._fixed[idx].any()), bool(self._tunable[idx].any()))
        if len(self._vr_cache) < 1024:
            self._vr_cache[key] = hit
        return hit

    def _retune(self, tunable: bool) -> None:
        """A tunable parameter set mid-run (fmi2SetXXX between steps): let the block refresh."""
        if tunable and self.block.initialized:
            try:
                self.block.validate()  # the new value's range, as at initialisation
                self.block.retune()
            except Exception as exc:
                self._fail("set", exc)
                raise

    def _guard_set(self, idx: np.ndarray, fixed: bool) -> None:
        if fixed and self.block.initialized:
            name = self._scalars[int(idx[np.flatnonzero(self._fixed[idx])[0]])].name
            exc = SainsInputError(f"{self.instance_name}.{name}", "(set after initialisation)",
                                  "is a fixed parameter: set it before initialisation")
            self._fail("set", exc)
            raise exc

    # -- vectorised access ------------------------------------------------------------------
    def get_real(self, vrs):
        return self.block.r[self._check_vrs(vrs, "r")[1]].tolist()

    def set_real(self, vrs, values):
        idx, slots, fixed, tunable = self._check_vrs(vrs, "r")
        self._guard_set(idx, fixed)
        self.block.r[slots] = values
        self._retune(tunable)

    def get_integer(self, vrs):
        return self.block.i[self._check_vrs(vrs, "i")[1]].tolist()

    def set_integer(self, vrs, values):
        idx, slots, fixed, tunable = self._check_vrs(vrs, "i")
        self._guard_set(idx, fixed)
        self.block.i[slots] = values
        self._retune(tunable)

    def get_boolean(self, vrs):
        return [bool(x) for x in self.block.i[self._check_vrs(vrs, "b")[1]]]

    def set_boolean(self, vrs, values):
        idx, slots, fixed, tunable = self._check_vrs(vrs, "b")
        self._guard_set(idx, fixed)
        self.block.i[slots] = [1 if v else 0 for v in values]
        self._retune(tunable)

    def get_string(self, vrs):
        return [self.block.s[int(s)] for s in self._check_vrs(vrs, "s")[1]]

    def set_string(self, vrs, values):
        idx, slots, fixed, tunable = self._check_vrs(vrs, "s")
        self._guard_set(idx, fixed)
        for s, v in zip(slots, values):
            self.block.s[int(s)] = str(v)
        self._retune(tunable)

    # -- lifecycle --------------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time_s = float(start_time or 0.0)

    def exit_initialization_mode(self):
        try:
            self.block.initialize(self.start_time_s)
        except Exception as exc:  # reported as fmi2Error by the shim
            self._fail("initialisation", exc)
            raise

    def do_step(self, current_time, step_size):
        """pythonfmu's doStep (an FMU whose shim makes no direct steps, and a failed step the shim passes
        on): :meth:`_step_direct`, its failure raised for pythonfmu to report."""
        if self._step_direct(float(current_time), float(step_size)):
            raise RuntimeError(self.failed)
        return True

    def _step_direct(self, current_time: float, step_size: float) -> int:
        """fmi2DoStep as the FMU's shim calls it (see "Direct steps" in ``fmus/shim``): 0 when the block
        stepped; 1 when it did not, the failure held in ``failed`` and logged, after which the shim passes
        the call to pythonfmu, whose :meth:`do_step` refuses it and reports the messages as fmi2Error.
        Nothing escapes: an interruption in the block's step fails the instance (its state is partial)."""
        if self.failed:
            return 1
        try:
            self.block.do_step(current_time, step_size)
        except BaseException as exc:  # noqa: BLE001 - reported through the FMI status, as do_step does
            self._fail(f"doStep at t={current_time:g} s", exc)
            return 1
        return 0

    def terminate(self):
        close = getattr(self.block, "close", None)  # a replay block in network mode: release its port
        if close is not None:
            close()

    # -- state ------------------------------------------------------------------------------
    def _get_fmu_state(self):
        return {"block": self.block.get_state(), "start_time_s": self.start_time_s, "failed": self.failed}

    def _set_fmu_state(self, state):
        if isinstance(state, _UnreadableState):
            exc = SainsInputError(f"{self.instance_name} FMU state", "(serialized bytes)", state.reason)
            self._fail("fmi2SetFMUstate", exc)
            raise exc
        self.block.set_state(state["block"])
        self.start_time_s = state["start_time_s"]
        self.failed = state["failed"]

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return state_codec.dumps(state)  # JSON + npz with a version and a SHA-256: never pickle

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        try:  # must not raise (a static method cannot compensate pythonfmu's releases)
            return state_codec.loads(data)
        except Exception as exc:  # noqa: BLE001
            return _UnreadableState(f"is not a serialized sains FMU state: it {exc}")

    # -- model description ------------------------------------------------------------------
    def to_xml(self, model_options=dict()):
        if not self.vars:
            self._register_variables()
        root = super().to_xml(model_options)
        units = sorted({sc.port.unit for sc in self._scalars if sc.port.type == "Real" and sc.port.unit})
        ud = ET.Element("UnitDefinitions")
        for u in units:  # Modelica unit names (sains.si_units); a ValueError names a bad one
            ue = ET.SubElement(ud, "Unit", {"name": u})
            base = base_unit(u)
            if base is not None:  # None: a rational exponent, which BaseUnit (xs:int) cannot hold
                ET.SubElement(ue, "BaseUnit", {k: str(v) for k, v in base.items()})
        # schema order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
        pos = list(root).index(root.find("CoSimulation")) + 1
        root.insert(pos, ud)
        mv = root.find("ModelVariables")
        for sv, sc in zip(mv, self._scalars):
            if sc.port.type == "Real" and sc.port.unit:
                sv.find("Real").set("unit", sc.port.unit)
        ms = root.find("ModelStructure")
        for child in list(ms):
            ms.remove(child)
        outs = [k + 1 for k, sc in enumerate(self._scalars) if sc.port.causality == "output"]
        if outs:
            o = ET.SubElement(ms, "Outputs")
            for i in outs:
                # co-simulation outputs change only in doStep: no direct feedthrough
                ET.SubElement(o, "Unknown", {"index": str(i), "dependencies": ""})
            iu = ET.SubElement(ms, "InitialUnknowns")
            for i in outs:
                ET.SubElement(iu, "Unknown", {"index": str(i)})
        return root


for _name in _ENTRY_POINTS:
    setattr(SainsSlave, _name, _compensated(getattr(SainsSlave, _name)))
del _name
