"""Calling the compiled step loop without numba's dispatcher (issue 14: ≤ 20 µs per step
from Python): :class:`FastPath`, used by :class:`avtflock.sim.engine.Simulation`."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from numba.core.typing.typeof import Purpose, typeof

if TYPE_CHECKING:
    from avtflock.sim.engine import Simulation


class FastPath:
    """The compiled loop's overload for one :class:`Simulation`'s argument types, called
    without numba's dispatcher.

    At every call the dispatcher types every argument (``typeof`` of a NamedTuple of arrays
    is slow Python: most of the ~100 µs a one-step call of the paper scenario cost) before it
    calls the overload's entry point, which only unboxes them (~10 µs for its ~70 arrays;
    benchmarks/step_overhead.py). After a call through the
    dispatcher (which compiled or loaded the loop and checked the types), :meth:`resolve`
    types the arguments once and finds the overload it ran (an exact match of every type,
    else none: then every call keeps going through the dispatcher). The next calls go
    straight to ``overloads[signature].entry_point`` as long as the Simulation passes the
    same argument objects (NamedTuples are immutable: the same NamedTuple holds the same
    arrays), or new ones of the same numba types (:meth:`adopt`: the ``World`` rebuilt when
    the reference window moves, typed once). The scalars fixed at :meth:`Simulation.reset`
    (``n_steps``, ``dt``, the controller, ``use_cells``, ``n_blocks``) are this object's;
    the others (steps, row, flags) are Python ints and bools. A wrong type never reaches
    the entry point (the machine code would read the memory as the type it was compiled
    for) — but for an array changed in place (its ``shape``, ``dtype`` or flags reassigned),
    which only the engine's private attributes reach (:class:`Simulation` hands out
    read-only views); a scalar of another type would be converted, not misread.
    ``NUMBA_DISABLE_JIT=1``: the loop is a Python function, without overloads: no fast path
    (``entry`` None).
    """

    __slots__ = ("entry", "state", "world", "obstacles", "records", "recording", "scratch",
                 "types", "fixed", "head", "mid", "tail")  # fmt: skip

    def __init__(self, entry: Any, sim: Simulation | None = None, types: tuple = ()) -> None:
        self.entry = entry  # None: no fast path
        self.types = types  # the numba types of the objects of _objects()
        self.state = self.world = self.obstacles = None  # (no fast path: never the objects)
        self.records = self.recording = self.scratch = None
        if sim is not None:
            self.fixed = (sim._n_steps, sim._dt, sim._controller, sim._use_cells, sim._blocks)
            self._take(sim)

    @staticmethod
    def _objects(sim: Simulation) -> tuple[Any, ...]:
        return (sim._state, sim._world, sim._obstacles, sim._records, sim._recording,
                sim._scratch)  # fmt: skip

    def _take(self, sim: Simulation) -> None:
        """Call with ``sim``'s argument objects from now on."""
        st, w, obs, records, recording, sc = self._objects(sim)
        n_steps, dt, controller, use_cells, blocks = self.fixed
        self.state, self.world, self.obstacles = st, w, obs
        self.records, self.recording, self.scratch = records, recording, sc
        # the arguments between k0, k1, the world, the row and the flags
        self.head = (n_steps, dt, st)
        self.mid = (obs, controller, *records, recording)
        self.tail = (use_cells, blocks, sc)

    @classmethod
    def resolve(cls, loop: Any, args: tuple[Any, ...], sim: Simulation) -> FastPath:
        """The overload ``loop`` (a numba dispatcher) has for ``args``' types exactly (the
        arguments ``sim`` has just passed it)."""
        overloads = getattr(loop, "overloads", None)
        if not overloads:  # NUMBA_DISABLE_JIT=1: a plain function
            return cls(None)
        try:
            cres = overloads.get(tuple(_numba_type(a) for a in args))
            types = tuple(_numba_type(o) for o in cls._objects(sim))
        except Exception:  # an argument numba cannot type as it did: stay with the dispatcher
            cres = None
        if cres is None:
            return cls(None)
        return cls(cres.entry_point, sim, types)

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
