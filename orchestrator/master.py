"""Fixed-step co-simulation master, shared by the in-process and FMU backends.

The master runs a :class:`~orchestrator.ssp.SystemDescription`: it
instantiates each component through a backend adapter, sets its parameters,
initialises it, then steps all components with a fixed communication step,
moving every connection's values between steps.

* Gauss-Seidel (default): components step in the order of the system
  (vehicle, sensors, filter); each one's inputs are set just before it steps,
  from outputs that may already be at the end of the step.
* Jacobi: every input is set from the outputs at the start of the step, then
  all components step (what libcosim and ecos do).
* Multi-rate: a component with ``step_multiple = m`` steps once every ``m``
  communication steps, over ``m * dt``, at the end of its macro step.

Adapters present one small interface (``get``/``set`` by value reference and
kind, ``do_step``, ``get_state``/``set_state``); every call that can fail goes
through the adapter, which raises :class:`ComponentError` naming the
component and carrying its logged message.
"""

from __future__ import annotations

import functools
import gc
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sains import state_codec
from sains.errors import SainsInputError

from .ssp import SystemDescription

__all__ = ["ComponentError", "InProcessComponent", "Master", "RunStatus", "terminate_all", "terminating"]


class ComponentError(RuntimeError):
    """A component failed during the run (its message is the component's own)."""

    def __init__(self, component: str, message: str):
        self.component = component
        self.message = message
        super().__init__(f"component {component}: {message}")


def reader(adapter, kind: str, refs: np.ndarray) -> Callable[[], np.ndarray]:
    """``adapter.get(kind, refs)`` as a function of no arguments: the adapter's own (an FMU's does the
    per-call work once), else the call itself."""
    make = getattr(adapter, "reader", None)
    return make(kind, refs) if make is not None else functools.partial(adapter.get, kind, refs)


def writer(adapter, kind: str, refs: np.ndarray) -> Callable[[np.ndarray], None]:
    """``adapter.set(kind, refs, values)`` as a function of the values (see :func:`reader`)."""
    make = getattr(adapter, "writer", None)
    return make(kind, refs) if make is not None else functools.partial(adapter.set, kind, refs)


class InProcessComponent:
    """A sains block run directly in this process."""

    backend = "inprocess"

    def __init__(self, name: str, block_cls):
        self.name = name
        self.block = block_cls(name)
        self.block_cls = block_cls

    # value references are (kind, slot) resolved from the block layout
    def ref(self, scalar_name: str) -> tuple[str, int]:
        sc = self.block.layout().by_name.get(scalar_name)
        if sc is None:
            raise SainsInputError(f"{self.name} variable", scalar_name, "is not a variable of this component")
        kind = "r" if sc.port.type == "Real" else "b" if sc.port.type == "Boolean" else "i" if sc.port.type == "Integer" else "s"
        return kind, sc.slot

    def set_parameter(self, name: str, value: Any) -> None:
        self.block.set(name, value)

    def initialize(self, t0_s: float) -> None:
        try:
            self.block.initialize(t0_s)
        except SainsInputError:
            raise
        except Exception as exc:  # a model failure, reported as the component's error
            raise ComponentError(self.name, f"{type(exc).__name__}: {exc}") from exc

    def get(self, kind: str, refs: np.ndarray) -> np.ndarray:
        if kind == "r":
            return self.block.r[refs]
        return self.block.i[refs]

    def set(self, kind: str, refs: np.ndarray, values: np.ndarray) -> None:
        if kind == "r":
            self.block.r[refs] = values
        else:
            self.block.i[refs] = values

    def do_step(self, t_s: float, dt_s: float) -> None:
        try:
            self.block.do_step(t_s, dt_s)
        except Exception as exc:
            raise ComponentError(self.name, f"{type(exc).__name__}: {exc}") from exc

    def get_state(self) -> bytes:  # the FMUs' serialization (sains.state_codec): no pickle
        return state_codec.dumps(self.block.get_state())

    def set_state(self, blob: bytes) -> None:
        self.block.set_state(state_codec.loads(blob))

    def terminate(self) -> None:
        pass


@dataclass
class RunStatus:
    steps_done: int = 0
    t_s: float = 0.0
    error: ComponentError | None = None
    overruns: int = 0
    worst_lag_s: float = 0.0
    wall_s: float = 0.0
    checkpoints: list = field(default_factory=list)


class Master:
    """Fixed-step master over adapters keyed by component name."""

    def __init__(self, system: SystemDescription, adapters: dict[str, Any], step_size_s: float,
                 coupling: str = "gauss-seidel"):
        if coupling not in ("gauss-seidel", "jacobi"):
            raise SainsInputError("coupling", coupling, "allowed values are gauss-seidel, jacobi")
        if not (step_size_s > 0 and math.isfinite(step_size_s)):
            raise SainsInputError("step_size_s", step_size_s, "must be a positive finite number")
        self.system = system
        self.adapters = adapters
        self.order = [c.name for c in system.components]
        self.multiple = {c.name: max(1, int(c.step_multiple)) for c in system.components}
        self.dt = float(step_size_s)
        self.coupling = coupling
        # per source: the connected outputs of each kind, fetched once after the source steps;
        # per destination: one set per kind, gathered from the sources' fetched values
        outs: dict[str, dict[str, list]] = {n: {} for n in self.order}
        out_names: dict[str, dict[str, list[str]]] = {n: {} for n in self.order}
        ins: dict[str, dict[str, list]] = {n: {} for n in self.order}
        for a, pa, b, pb in system.connections:
            ka, ra = adapters[a].ref(pa)
            kb, rb = adapters[b].ref(pb)
            if ka != kb:
                raise SainsInputError("connection", f"{a}.{pa} -> {b}.{pb}",
                                      f"connects a {ka} variable to a {kb} variable")
            if ra not in outs[a].setdefault(ka, []):
                outs[a][ka].append(ra)
                out_names[a].setdefault(ka, []).append(pa)
            ins[b].setdefault(kb, []).append((rb, a, ra))
        self.out_refs = {n: {k: np.array(v) for k, v in d.items()} for n, d in outs.items()}
        #: scalar names of the connected outputs, in the order of out_refs
        self.out_names = out_names
        #: the connected outputs' values as last fetched, and (fetch_vals) those with the watched ones after them
        self.out_vals: dict[str, dict[str, np.ndarray]] = {n: {} for n in self.order}
        self.fetch_vals: dict[str, dict[str, np.ndarray]] = {n: {} for n in self.order}
        self._n_connected = {n: {k: len(v) for k, v in d.items()} for n, d in outs.items()}
        # per destination and kind, its sources: (source, dst, pos_src, or None when the source's connected
        # outputs go all and in order; the key of what was sent), and the writer (see writer()) of the dst of
        # each combination of sources met (_transfer_into: one set per kind, a source's values sent only when
        # they are new)
        self._in_groups: dict[str, list] = {}
        for b, kinds in ins.items():
            groups = []
            for k, items in kinds.items():
                parts = []
                for a in dict.fromkeys(src for _, src, _ in items):
                    pos_src = {r: j for j, r in enumerate(outs[a][k])}
                    sel = [(rb, pos_src[ra]) for rb, src, ra in items if src == a]
                    pos = np.array([p for _, p in sel])
                    whole = np.array_equal(pos, np.arange(len(outs[a][k])))
                    parts.append((a, np.array([rb for rb, _ in sel]), None if whole else pos, (b, a, k)))
                groups.append((k, parts, {}))
            self._in_groups[b] = groups
        self.fetch_count = {n: 0 for n in self.order}
        #: per component: its value tables and (kind, reader of its refs, connected count) (_fetch)
        self._fetch_plans: dict[str, tuple] = {}
        self.sent: dict[tuple, int] = {}
        self.step_index = 0

    # -- lifecycle ---------------------------------------------------------------------------
    def initialize(self, t0_s: float = 0.0) -> None:
        for name in self.order:
            ad = self.adapters[name]
            params = self.system.component(name).parameters
            batch = getattr(ad, "set_parameters", None)  # an FMU: one set call per type
            if batch is not None:
                batch(params.items())
                continue
            for pname, value in params.items():
                ad.set_parameter(pname, value)
        # initialise in order, feeding each component its upstream initial outputs
        for name in self.order:
            self._transfer_into(name, partial=True)
            self.adapters[name].initialize(t0_s)
            self._fetch(name)
        for name in self.order:
            self._transfer_into(name, force=True)
        self.t0_s = t0_s
        self.step_index = 0

    def watch(self, name: str, kind: str, refs) -> np.ndarray:
        """Fetch these outputs of ``name`` too, in the same get as its connected ones (a recorder reads
        them from :attr:`fetch_vals` instead of getting them again); returns their positions there.
        Call before :meth:`initialize`."""
        cur = self.out_refs[name].get(kind, np.zeros(0, dtype=np.int64)).tolist()
        self._n_connected[name].setdefault(kind, len(cur))
        pos = []
        for r in np.asarray(refs).tolist():
            if r not in cur:
                cur.append(r)
            pos.append(cur.index(r))
        self.out_refs[name][kind] = np.array(cur)
        self._fetch_plans.clear()
        return np.array(pos, dtype=np.int64)

    def _fetch(self, name: str) -> None:
        plan = self._fetch_plans.get(name)
        if plan is None:  # made at the first fetch, after every watch (watch clears them)
            n_conn = self._n_connected[name]
            ad = self.adapters[name]
            plan = self._fetch_plans[name] = (self.out_vals[name], self.fetch_vals[name],
                                              [(k, reader(ad, k, refs), n_conn[k])
                                               for k, refs in self.out_refs[name].items()])
        vals, allv, items = plan
        for k, read, n in items:
            v = allv[k] = read()
            vals[k] = v if len(v) == n else v[:n]
        self.fetch_count[name] += 1

    def _transfer_into(self, name: str, partial: bool = False, force: bool = False) -> None:
        """Set ``name``'s inputs from its sources' fetched outputs: those of the sources that have new
        values since the last transfer, in one set call per kind."""
        ad = self.adapters[name]
        out_vals, fetch_count, sent = self.out_vals, self.fetch_count, self.sent
        for k, parts, dst_of in self._in_groups[name]:
            chosen = []
            for j, (a, _, _, key) in enumerate(parts):
                if k not in out_vals[a]:
                    if partial:
                        continue  # upstream not initialised yet (initialisation order)
                    raise RuntimeError(f"{a} has no outputs yet")
                count = fetch_count[a]
                if not force and sent.get(key) == count:
                    continue  # unchanged since the last transfer
                sent[key] = count
                chosen.append(j)
            if not chosen:
                continue
            values = []
            for j in chosen:
                a, _, pos_src, _ = parts[j]
                v = out_vals[a][k]
                values.append(v if pos_src is None else v[pos_src])
            combo = tuple(chosen)
            write = dst_of.get(combo)
            if write is None:
                dst = parts[chosen[0]][1] if len(chosen) == 1 else np.concatenate([parts[j][1] for j in chosen])
                write = dst_of[combo] = writer(ad, k, dst)
            write(values[0] if len(values) == 1 else np.concatenate(values))

    def step(self) -> None:
        """One communication step of the whole system."""
        k = self.step_index
        t = self.t0_s + k * self.dt
        due = [n for n in self.order if (k + 1) % self.multiple[n] == 0]
        if self.coupling == "gauss-seidel":
            for name in due:
                self._transfer_into(name)
                m = self.multiple[name]
                self.adapters[name].do_step(t + self.dt - m * self.dt, m * self.dt)
                self._fetch(name)
        else:
            for name in due:
                self._transfer_into(name)
            for name in due:
                m = self.multiple[name]
                self.adapters[name].do_step(t + self.dt - m * self.dt, m * self.dt)
            for name in due:
                self._fetch(name)
        self.step_index = k + 1

    @property
    def time_s(self) -> float:
        return self.t0_s + self.step_index * self.dt

    def run(self, n_steps: int, on_step: Callable[[int, float], None] | None = None,
            realtime_factor: float | None = None, status: RunStatus | None = None) -> RunStatus:
        """Run ``n_steps`` steps; stop at the first component error (recorded in the status)."""
        st = status or RunStatus()
        # what exists now lives through the loop: out of the collector's full passes (gc.freeze), which
        # would scan it again and again (the FMU backend's modules and fmpy's objects: 22 ms a run)
        gc.freeze()
        try:
            self._run(n_steps, on_step, realtime_factor, st)
        finally:
            gc.unfreeze()
        return st

    def _run(self, n_steps: int, on_step, realtime_factor: float | None, st: RunStatus) -> None:
        wall0 = time.perf_counter()
        sim0 = self.time_s
        for _ in range(n_steps):
            try:
                self.step()
            except ComponentError as exc:
                st.error = exc
                break
            st.steps_done += 1
            st.t_s = self.time_s
            if realtime_factor:
                target = (self.time_s - sim0) / realtime_factor
                lag = (time.perf_counter() - wall0) - target
                if lag > 0.0:
                    if lag > 1e-3:
                        st.overruns += 1
                        st.worst_lag_s = max(st.worst_lag_s, lag)
                else:
                    time.sleep(-lag)
            if on_step is not None:
                on_step(self.step_index, self.time_s)
        st.wall_s += time.perf_counter() - wall0

    def get_state(self) -> dict:
        return {"step_index": self.step_index, "t0_s": self.t0_s,
                "components": {n: self.adapters[n].get_state() for n in self.order}}

    def set_state(self, state: dict) -> None:
        for n in self.order:
            self.adapters[n].set_state(state["components"][n])
        self.step_index = int(state["step_index"])
        self.t0_s = float(state["t0_s"])
        for n in self.order:
            self._fetch(n)
        self.sent.clear()
        for n in self.order:
            self._transfer_into(n, force=True)

    def terminate(self) -> None:
        terminate_all(self.adapters[n] for n in self.order)


@contextmanager
def collector_paused() -> Iterator[None]:
    """The cyclic garbage collector off inside (and back as it was after): for a run's start-up, which
    makes many objects that live on (FMU variables, block stores, model tables) and would otherwise
    trigger full collections that scan every object of the process again and again."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def terminate_all(adapters) -> None:
    """Terminate every adapter; one refusing to terminate does not stop the others."""
    for a in adapters:
        try:
            a.terminate()
        except Exception:  # noqa: BLE001 - terminating after a failure must not mask it
            pass


@contextmanager
def terminating(adapters: dict[str, Any]) -> Iterator[dict[str, Any]]:
    """Terminate every adapter in ``adapters`` if the block raises (or is interrupted), then re-raise.

    ``adapters`` may be filled inside the block: those present when it fails are terminated.
    """
    try:
        yield adapters
    except BaseException:
        terminate_all(list(adapters.values()))
        raise
