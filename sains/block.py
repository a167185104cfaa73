"""The block interface shared by the in-process runner and the FMUs.

A block is one class that declares its parameters, inputs and outputs as
:class:`Port` objects, and implements :meth:`Block.setup` (called once at
initialisation, after parameters are set) and :meth:`Block.step` (one
communication step).  Every scalar lives in one of three stores:

* ``block.r``: a float64 array of every Real scalar (parameters, inputs, outputs);
* ``block.i``: an int64 array of every Integer and Boolean scalar;
* ``block.s``: a list of every String scalar.

A port is a slice of its store, so ``block.port_view('f_ic_c_mps2')`` is a
numpy view and a master moves a whole connection set with one fancy-indexed
copy.  A vector port ``x`` of size 3 expands to the FMI structured names
``x[1]``, ``x[2]``, ``x[3]``; a matrix port of shape (k, 3) to ``x[1,1]`` ...
``x[k,3]``.  The FMU wrappers in ``fmus/`` map FMI value references onto the
same stores, so a block runs unchanged in-process or inside an FMU.

No block reaches into another: all traffic goes through declared variables.
:meth:`Block.get_state` and :meth:`Block.set_state` cover everything,
including random generators and covariances, so a run can be checkpointed and
resumed bit for bit.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .errors import SainsInputError

__all__ = ["Port", "Block", "Scalar", "real", "integer", "boolean", "string"]

_KINDS = {"Real": "r", "Integer": "i", "Boolean": "i", "String": "s"}


@dataclass(frozen=True)
class Port:
    """A named, typed, possibly vector-valued variable of a block."""

    name: str
    causality: str  # "parameter" | "input" | "output"
    type: str = "Real"  # "Real" | "Integer" | "Boolean" | "String"
    start: Any = 0.0
    unit: str = ""  # SI unit for Real ports ("m", "m/s", "rad", "1", ...)
    description: str = ""
    shape: tuple[int, ...] = ()
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] = ()
    #: "fixed" / "tunable" for parameters; outputs and inputs get
    #: "continuous" (Real) or "discrete" (Integer, Boolean, String).
    variability: str = ""
    #: an output's dependencies on inputs (FMI ModelStructure); None = all inputs
    depends_on: tuple[str, ...] | None = None
    #: the unit a user writes in a scenario file (a key of :data:`sains.units.USER_UNITS`);
    #: "" = the SI unit itself
    user_unit: str = ""
    #: where a parameter's value comes from in a scenario: "" = a key of the block's own
    #: section (named by :func:`sains.units.user_key`); "scenario", "site", "truth" or
    #: "seed" = set by the assembly from those scenario fields; "<block>.<port>" = the
    #: filter's model of another block's parameter, which defaults to that parameter's
    #: value and may be overridden in the block's own section
    origin: str = ""
    #: a list parameter of variable length: a scenario gives between ``min_count`` and ``size``
    #: entries, the rest are padded with zeros and the number given goes to the Integer
    #: parameter ``count_port`` (whose origin is "count"); 0 = a fixed-length list
    min_count: int = 0
    count_port: str = ""

    @property
    def size(self) -> int:
        return math.prod(self.shape) if self.shape else 1

    @property
    def kind(self) -> str:
        return _KINDS[self.type]

    @property
    def fmi_variability(self) -> str:
        if self.variability:
            return self.variability
        if self.causality == "parameter":
            return "fixed"
        return "continuous" if self.type == "Real" else "discrete"

    def scalar_names(self) -> list[str]:
        if not self.shape:
            return [self.name]
        if len(self.shape) == 1:
            return [f"{self.name}[{k + 1}]" for k in range(self.shape[0])]
        rows, cols = self.shape
        return [f"{self.name}[{r + 1},{c + 1}]" for r in range(rows) for c in range(cols)]

    def start_values(self) -> list[Any]:
        if isinstance(self.start, (list, tuple, np.ndarray)):
            vals = list(np.asarray(self.start, dtype=object).ravel())
            if len(vals) != self.size:
                raise ValueError(f"port {self.name}: start has {len(vals)} values, shape {self.shape}")
            return vals
        return [self.start] * self.size


def real(name, causality, start=0.0, unit="", description="", **kw) -> Port:
    return Port(name, causality, "Real", start, unit, description, **kw)


def integer(name, causality, start=0, description="", **kw) -> Port:
    return Port(name, causality, "Integer", start, "", description, **kw)


def boolean(name, causality, start=False, description="", **kw) -> Port:
    return Port(name, causality, "Boolean", start, "", description, **kw)


def string(name, causality, start="", description="", **kw) -> Port:
    return Port(name, causality, "String", start, "", description, **kw)


@dataclass(frozen=True)
class Scalar:
    """One scalar of a block's interface (one FMI ScalarVariable)."""

    name: str
    port: Port
    kind: str  # "r" | "i" | "s"
    slot: int  # index into the block's store of that kind
    element: int  # index within the port
    start: Any


class _Layout:
    """The scalar layout of a block class, computed once per class."""

    def __init__(self, ports: Sequence[Port]):
        names = [p.name for p in ports]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"duplicate ports {sorted(dup)}")
        counts = {"r": 0, "i": 0, "s": 0}
        self.ports = {p.name: p for p in ports}
        self.port_slot: dict[str, tuple[str, int]] = {}
        self.scalars: list[Scalar] = []
        for p in ports:
            if p.causality not in ("parameter", "input", "output"):
                raise ValueError(f"port {p.name}: bad causality {p.causality}")
            k = p.kind
            self.port_slot[p.name] = (k, counts[k])
            for e, (n, v) in enumerate(zip(p.scalar_names(), p.start_values())):
                self.scalars.append(Scalar(n, p, k, counts[k] + e, e, v))
            counts[k] += p.size
        self.counts = counts
        self.by_name = {s.name: s for s in self.scalars}
        r0 = np.zeros(counts["r"])
        i0 = np.zeros(counts["i"], dtype=np.int64)
        s0: list[str] = [""] * counts["s"]
        for s in self.scalars:
            if s.kind == "r":
                r0[s.slot] = float(s.start)
            elif s.kind == "i":
                i0[s.slot] = int(s.start)
            else:
                s0[s.slot] = str(s.start)
        self.r0, self.i0, self.s0 = r0, i0, s0


#: the Python type of a scalar's value, by FMI type (:meth:`Block._typed`)
_CASTS = {"Real": float, "Integer": int, "Boolean": bool}


class Block:
    """Base class of every sains block (vehicle, sensors, filter).

    Subclasses set ``NAME``, ``DESCRIPTION`` and ``PORTS`` and implement
    :meth:`setup` and :meth:`step`; they may extend :meth:`validate`,
    :meth:`_internal_state` and :meth:`_restore_internal_state`.
    """

    NAME: ClassVar[str] = "block"
    DESCRIPTION: ClassVar[str] = ""
    PORTS: ClassVar[tuple[Port, ...]] = ()
    _layouts: ClassVar[dict[type, _Layout]] = {}

    def __init__(self, instance_name: str | None = None):
        self.instance_name = instance_name or self.NAME
        lay = self.layout()
        self.r = lay.r0.copy()
        self.i = lay.i0.copy()
        self.s = list(lay.s0)
        self.initialized = False
        self.time_s = 0.0
        # cached views of every numeric port into the stores (the stores are never reallocated)
        self.v = {name: self.port_view(name) for name, p in lay.ports.items() if p.kind != "s"}
        #: numeric scalars by FMI name, as :meth:`value` first read them: (store, slot, type)
        self._readers: dict[str, tuple] = {}

    # -- declaration -------------------------------------------------------------
    @classmethod
    def layout(cls) -> _Layout:
        lay = Block._layouts.get(cls)
        if lay is None:
            lay = Block._layouts[cls] = _Layout(cls.PORTS)
        return lay

    @classmethod
    def ports(cls, causality: str | None = None) -> list[Port]:
        return [p for p in cls.PORTS if causality is None or p.causality == causality]

    @classmethod
    def scalars(cls) -> list[Scalar]:
        return cls.layout().scalars

    # -- value access ------------------------------------------------------------
    def _store(self, kind: str):
        return self.r if kind == "r" else self.i if kind == "i" else self.s

    def port_view(self, name: str):
        """A view of a port's scalars (numpy view for Real/Integer; list copy for String)."""
        lay = self.layout()
        kind, off = lay.port_slot[name]
        p = lay.ports[name]
        if kind == "s":
            return self.s[off:off + p.size]
        view = self._store(kind)[off:off + p.size]
        return view.reshape(p.shape) if len(p.shape) > 1 else view

    def value(self, name: str):
        """A scalar's value by FMI name, or a whole port's value by port name."""
        hit = self._readers.get(name)
        if hit is not None:  # a numeric scalar read before: its store, slot and type
            return hit[2](hit[0][hit[1]])
        lay = self.layout()
        sc = lay.by_name.get(name)
        if sc is not None:
            cast = _CASTS.get(sc.port.type)
            if cast is not None and sc.kind in ("r", "i"):
                self._readers[name] = (self._store(sc.kind), sc.slot, cast)
            v = self._store(sc.kind)[sc.slot]
            return self._typed(sc.port, v)
        if name in lay.ports:
            p = lay.ports[name]
            v = self.port_view(name)
            if not p.shape:
                return self._typed(p, v[0])
            return np.array(v, dtype=float) if p.kind == "r" else v.copy() if p.kind == "i" else list(v)
        raise SainsInputError(f"{self.instance_name} variable", name, "is not a variable of this block")

    @staticmethod
    def _typed(port: Port, v):
        if port.type == "Real":
            return float(v)
        if port.type == "Integer":
            return int(v)
        if port.type == "Boolean":
            return bool(v)
        return v

    def set(self, name: str, value) -> None:
        """Set a scalar by FMI name, or a whole port by port name."""
        lay = self.layout()
        sc = lay.by_name.get(name)
        targets: list[tuple[Scalar, Any]]
        if sc is not None:
            targets = [(sc, value)]
        elif name in lay.ports:
            p = lay.ports[name]
            flat = [value] if not p.shape else list(np.asarray(value, dtype=object).ravel())
            if len(flat) != p.size:
                raise SainsInputError(f"{self.instance_name}.{name}", value, f"needs {p.size} values")
            scal = [s for s in lay.scalars if s.port is p]
            targets = list(zip(scal, flat))
        else:
            raise SainsInputError(f"{self.instance_name} variable", name, "is not a variable of this block")
        tuned = self.initialized and any(s.port.fmi_variability == "tunable" for s, _ in targets)
        before = (self.r.copy(), self.i.copy(), list(self.s)) if tuned else None
        for s, v in targets:
            if self.initialized and s.port.causality == "parameter" and s.port.fmi_variability == "fixed":
                raise SainsInputError(f"{self.instance_name}.{s.name}", v,
                                      "is a fixed parameter: set it before initialisation")
            self._assign(s, v)
        if tuned:
            try:
                self.validate()
            except SainsInputError:
                self.r[:], self.i[:], self.s[:] = before  # a refused mid-run value leaves the block as it was
                raise
            self.retune()

    def retune(self) -> None:
        """Called after a tunable parameter was set mid-run (after initialisation): a block that
        keeps a value derived from one (rather than reading it at each step) refreshes it here."""

    def _assign(self, s: Scalar, v) -> None:
        field_name = f"{self.instance_name}.{s.name}"
        if s.kind == "r":
            try:
                self.r[s.slot] = float(v)
            except (TypeError, ValueError):
                raise SainsInputError(field_name, v, "must be a number") from None
        elif s.kind == "i":
            if isinstance(v, (bool, np.bool_)):
                self.i[s.slot] = int(v)
                return
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise SainsInputError(field_name, v, "must be an integer") from None
            if not math.isfinite(fv) or fv != int(fv):
                raise SainsInputError(field_name, v, "must be an integer")
            self.i[s.slot] = int(fv)
        else:
            if not isinstance(v, str):
                raise SainsInputError(field_name, v, "must be a string")
            self.s[s.slot] = v

    def param(self, name: str):
        """A parameter's value: float/int/bool/str, or an array for vector ports."""
        return self.value(name)

    # -- lifecycle ----------------------------------------------------------------
    def validate(self) -> None:
        """Check every parameter against its declared type, range and choices."""
        lay = self.layout()
        for s in lay.scalars:
            p = s.port
            if p.causality != "parameter":
                continue
            field_name = f"{self.instance_name}.{s.name}"
            v = self._store(s.kind)[s.slot]
            if p.type == "Real":
                if not math.isfinite(v):
                    raise SainsInputError(field_name, float(v), "must be a finite number")
            if p.type in ("Real", "Integer"):
                lo, hi = p.min, p.max
                if (lo is not None and v < lo) or (hi is not None and v > hi):
                    lo_s = "-inf" if lo is None else f"{lo:g}"
                    hi_s = "inf" if hi is None else f"{hi:g}"
                    raise SainsInputError(field_name, self._typed(p, v), f"allowed range is [{lo_s}, {hi_s}]")
            if p.type == "Boolean" and v not in (0, 1):
                raise SainsInputError(field_name, int(v), "must be a Boolean (0 or 1)")
            if p.choices and v not in p.choices:
                raise SainsInputError(field_name, v, "allowed values are " + ", ".join(p.choices))

    def initialize(self, start_time_s: float = 0.0) -> None:
        """Validate parameters, build the models and compute the initial outputs."""
        self.validate()
        self.time_s = float(start_time_s)
        self.setup()
        self.initialized = True

    def do_step(self, t_s: float, dt_s: float) -> None:
        """Advance from ``t_s`` to ``t_s + dt_s`` using the current inputs."""
        if not self.initialized:
            raise RuntimeError(f"{self.instance_name}: do_step before initialize")
        if not (dt_s > 0.0 and math.isfinite(dt_s)):
            raise SainsInputError(f"{self.instance_name} step size", dt_s, "must be a positive finite number")
        self.step(t_s, dt_s)
        self.time_s = t_s + dt_s

    def setup(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def step(self, t_s: float, dt_s: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- state --------------------------------------------------------------------
    def _internal_state(self) -> dict:
        """Everything a subclass keeps outside the stores (override)."""
        return {}

    def _restore_internal_state(self, state: dict) -> None:
        """Inverse of :meth:`_internal_state` (override)."""

    def get_state(self) -> dict:
        """A deep, picklable snapshot of the whole block."""
        return {
            "block": type(self).__name__,
            "r": self.r.copy(),
            "i": self.i.copy(),
            "s": list(self.s),
            "initialized": self.initialized,
            "time_s": self.time_s,
            "internal": copy.deepcopy(self._internal_state()),
        }

    def set_state(self, state: dict) -> None:
        """Restore a snapshot taken by :meth:`get_state`."""
        if state.get("block") != type(self).__name__:
            raise SainsInputError(f"{self.instance_name} state", state.get("block"),
                                  f"must be a state of a {type(self).__name__} block")
        def restore_stores():
            self.r[:] = state["r"]
            self.i[:] = state["i"]
            self.s[:] = state["s"]

        restore_stores()
        if state["initialized"] and not self.initialized:
            self.time_s = state["time_s"]
            self.setup()  # build the models from the restored parameters
            restore_stores()
        self.initialized = state["initialized"]
        self.time_s = state["time_s"]
        if self.initialized:
            self._restore_internal_state(copy.deepcopy(state["internal"]))

    # -- helpers for subclasses -----------------------------------------------------
    def out(self, name: str):
        """Writable view of an output port."""
        return self.v[name]

    def inp(self, name: str):
        """View of an input port."""
        return self.v[name]


def rng_state(rng: np.random.Generator) -> dict:
    """A picklable snapshot of a numpy Generator."""
    return copy.deepcopy(rng.bit_generator.state)


def rng_from_state(state: dict) -> np.random.Generator:
    bg = getattr(np.random, state["bit_generator"])()
    bg.state = state
    return np.random.Generator(bg)

