"""Calling the compiled step loop without numba's dispatcher (issue 14: ≤ 20 µs per step
from Python): :class:`FastPath`, used by :class:`avtflock.sim.engine.Simulation`."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from numba.core.typing.typeof import Purpose, typeof
from numba.typed import List

from avtflock._jit import kernel
from avtflock.sim import _loop

if TYPE_CHECKING:
    from avtflock.sim.engine import Simulation


def _pack_impl(st, w, obs, records, rec, sc):
    """The loop's argument objects in a one-item typed list: unboxed at a call as one
    pointer, where the objects themselves are ~60 arrays (each array costs the entry point
    an allocation, a Python reference and reference counts, at every call). The item holds
    the same buffers (the loop's writes are the Simulation's arrays)."""
    out = List()
    out.append((st, w, obs, records, rec, sc))
    return out


_pack = kernel(_pack_impl, name="pack_loop_arguments")


def _run_packed_serial_impl(k0, k1, n_steps, dt, packed, controller, row, use_cells,
                            n_blocks, resume, pause):  # fmt: skip
    """:func:`avtflock.sim._loop.run_chunk` on the objects of :func:`_pack`."""
    st, w, obs, r, rec, sc = packed[0]
    return _loop.run_chunk(
        k0, k1, n_steps, dt, st, w, obs, controller, r.flocking, r.unicycle, r.sensors,
        r.estimator, r.multilateration, r.estimator_params, r.safety, rec, row, use_cells,
        n_blocks, sc, resume, pause,
    )  # fmt: skip


def _run_packed_parallel_impl(k0, k1, n_steps, dt, packed, controller, row, use_cells,
                              n_blocks, resume, pause):  # fmt: skip
    """:func:`avtflock.sim._loop.run_chunk_parallel` on the objects of :func:`_pack`."""
    st, w, obs, r, rec, sc = packed[0]
    return _loop.run_chunk_parallel(
        k0, k1, n_steps, dt, st, w, obs, controller, r.flocking, r.unicycle, r.sensors,
        r.estimator, r.multilateration, r.estimator_params, r.safety, rec, row, use_cells,
        n_blocks, sc, resume, pause,
    )  # fmt: skip


# (two functions, not one with a branch: each links only its own build of the loop)
_PACKED = {
    id(_loop.run_chunk): kernel(_run_packed_serial_impl, name="run_packed_serial"),
    id(_loop.run_chunk_parallel): kernel(_run_packed_parallel_impl, name="run_packed_parallel"),
}


class FastPath:
    """The compiled loop for one :class:`Simulation`'s argument types, called without numba's
    dispatcher and with its argument objects packed.

    At every call the dispatcher types every argument (``typeof`` of a NamedTuple of arrays
    is slow Python: most of the ~100 µs a one-step call of the paper scenario cost), and the
    entry point unboxes every array (~10 µs for ~60 arrays; benchmarks/step_overhead.py).
    After a call through the dispatcher (which compiled or loaded the loop and checked the
    types), :meth:`resolve` types the argument objects once, packs them into one typed list
    (:func:`_pack`) and takes the entry point of the loop's packed wrapper for that list's
    type (compiled or loaded once). The next calls go straight to that entry point with the
    packed list, a few integers and flags, as long as the Simulation passes the same
    argument objects (NamedTuples are immutable: the same NamedTuple holds the same arrays),
    or new ones of the same numba types (:meth:`adopt`: the ``World`` rebuilt when the
    reference window moves, typed and packed again). The scalars fixed at
    :meth:`Simulation.reset` (``n_steps``, ``dt``, the controller, ``use_cells``,
    ``n_blocks``) are this object's; the others (steps, row, flags) are Python ints and
    bools. A wrong type never reaches the entry point (the machine code would read the
    memory as the type it was compiled for) — but for an array changed in place (its
    ``shape``, ``dtype`` or flags reassigned), which only the engine's private attributes
    reach (:class:`Simulation` hands out read-only views); a scalar of another type would be
    converted, not misread. ``NUMBA_DISABLE_JIT=1``: the loop is a Python function, without
    overloads: no fast path (``entry`` None).
    """

    __slots__ = ("entry", "state", "world", "obstacles", "records", "recording", "scratch",
                 "types", "fixed", "packed")  # fmt: skip

    def __init__(
        self, entry: Any, sim: Simulation | None = None, types: tuple = (), blocks: int = 1
    ) -> None:
        self.entry = entry  # None: no fast path
        self.types = types  # the numba types of the objects of _objects()
        self.state = self.world = self.obstacles = None  # (no fast path: never the objects)
        self.records = self.recording = self.scratch = None
        if sim is not None:
            self.fixed = (sim._n_steps, sim._dt, sim._controller, sim._use_cells, blocks)
            self._take(sim)

    @staticmethod
    def _objects(sim: Simulation) -> tuple[Any, ...]:
        return (sim._state, sim._world, sim._obstacles, sim._records, sim._recording,
                sim._scratch)  # fmt: skip

    def _take(self, sim: Simulation) -> None:
        """Call with ``sim``'s argument objects from now on."""
        objects = self._objects(sim)
        self.state, self.world, self.obstacles, self.records, self.recording, self.scratch = objects
        self.packed = _pack(*objects)

    def arguments(self, k0: int, k1: int, row: int, resume: bool, pause: bool) -> tuple:
        """The entry point's arguments for a call of steps k0 … k1 − 1."""
        n_steps, dt, controller, use_cells, blocks = self.fixed
        return (k0, k1, n_steps, dt, self.packed, controller, row, use_cells, blocks, resume,
                pause)  # fmt: skip

    @classmethod
    def resolve(cls, loop: Any, args: tuple[Any, ...], sim: Simulation, blocks: int) -> FastPath:
        """The packed entry point of ``loop`` (a numba dispatcher) for ``args``' types exactly
        (the arguments ``sim`` has just passed it, ``blocks`` its blocks of robots)."""
        overloads = getattr(loop, "overloads", None)
        if not overloads or id(loop) not in _PACKED:  # NUMBA_DISABLE_JIT=1: plain functions
            return cls(None)
        try:
            if overloads.get(tuple(_numba_type(a) for a in args)) is None:
                return cls(None)
            types = tuple(_numba_type(o) for o in cls._objects(sim))
        except Exception:  # an argument numba cannot type as it did: stay with the dispatcher
            return cls(None)
        fast = cls(None, sim, types, blocks)
        packed = _PACKED[id(loop)]
        signature = tuple(_numba_type(a) for a in fast.arguments(0, 0, 0, False, False))
        fast.entry = packed.compile(signature)  # its entry point: compiled or loaded once
        return fast

    def adopt(self, sim: Simulation) -> bool:
        """Whether ``sim``'s argument objects, some of them new, have the types the entry
        point was compiled for (then it is called with them from now on)."""
        if self.entry is None:
            return False
        mine = (self.state, self.world, self.obstacles, self.records, self.recording,
                self.scratch)  # fmt: skip
        try:
            if any(
                a is not b and _numba_type(a) != t
                for a, b, t in zip(self._objects(sim), mine, self.types, strict=True)
            ):
                return False
        except Exception:
            return False
        self._take(sim)
        return True


def _numba_type(value: Any) -> Any:
    """The numba type the dispatcher gives ``value`` as an argument."""
    return typeof(value, Purpose.argument)
