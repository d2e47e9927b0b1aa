"""The numba rollout core called from jitted JAX code: XLA FFI targets of physics.rollout's control period.

``agent.physics=numba`` (the default of agent.backend=jax): the JAX learner's env steps the
reference physics itself, compiled by numba, with no Python in the loop. Two handlers of XLA's
typed FFI (``xla/ffi/api/c_api.h`` of jaxlib, API 0.3) are numba ``cfunc`` s, registered for the
CPU: one starts episodes (rollout.start_episode), one advances them a control period
(rollout.advance_period, the kernel ControlEnv.step and ControlVecEnv.step run), each over
every lane of a vmapped batch in one call (``vmap_method="broadcast_all"``: the handler reads
the batch from the buffers' shapes). So a JAX env on this physics gives the numba env's
transitions bit for bit (tests/test_jax_numba.py), and the question of agreement between two
physics does not arise.

Why not ``jax.pure_callback``: on this machine a Python callback costs about 200 us a call,
ten times the period of ten envs; an FFI call costs about half a microsecond.

The same pure functions as physics.jax_rollout (:func:`reset`, :func:`step`,
:func:`outcomes`), over :class:`NumbaState`: the core's state vector, and a window of the
segment buffer. The core keeps every segment of an episode (up to steps * MAX_PHASES + 1); a
period reads only those from the rod's and the samples' current segments on (and the last,
which the limit rule extends), so the state carries the :data:`WINDOW` segments from the
lowest of those, and the handler puts them back at their own indices of a scratch buffer
before it calls the core. A period that would need more (never seen; MAX_PHASES new ones a
period, and the pointers trail by at most two) fails the lane as the core fails a run: reward
NaN, done, outcomes NaN.

CPU only: on a GPU, agent.physics=jax (the XLA mirror). Imports jax and numba at import.
"""

from __future__ import annotations

import ctypes
import threading
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numba
import numpy as np
from numba import carray, types
from numba.extending import intrinsic

from pogo_cli.physics import jax_rollout as _mirror  # noqa: F401  (its XLA flags before the first JAX computation)
from pogo_cli.physics import jit as _jit
from pogo_cli.physics import rollout as _core
from pogo_cli.physics import simulator as _sim
from pogo_cli.physics.actuator import MAX_PHASES
from pogo_cli.physics.outcomes import NAMES

#: Segments the state carries: the lowest a period reads on, with room for a period's new ones.
WINDOW = 4 * MAX_PHASES
#: The state vector: the core's STATE_SIZE entries, then the window's first segment index.
_BASE = _core.STATE_SIZE
VALUES_SIZE = _core.STATE_SIZE + 1
_N_OUT = len(NAMES)
#: XLA FFI API version of the header these handlers follow (XLA_FFI_API_MAJOR / MINOR).
_FFI_MAJOR, _FFI_MINOR = 0, 3
_STEP_TARGET = "pogo_numba_period"
_RESET_TARGET = "pogo_numba_start"


class NumbaState(NamedTuple):
    """One env's episode as the numba core holds it: ``values`` (VALUES_SIZE,) the core's state
    vector (physics.rollout's indices) and the window's first segment index; ``window`` (4,
    WINDOW) the segments from there (starts s, accelerations m/s^2, the actuator's velocity m/s
    and position m); ``row`` the outcomes so far (physics.outcomes.NAMES' order and units)."""

    values: jax.Array
    window: jax.Array
    row: jax.Array

    # What the env reads, in the units and dtypes of physics.jax_rollout.EnvState's fields.
    act_x = property(lambda self: self.values[..., _core.ACT_X])
    act_v = property(lambda self: self.values[..., _core.ACT_V])
    period = property(lambda self: self.values[..., _core.PERIOD].astype(jnp.int64))
    x_end = property(lambda self: self.values[..., _core.X_END])
    v_end = property(lambda self: self.values[..., _core.V_END])
    episode_return = property(lambda self: self.values[..., _core.RETURN])
    done = property(lambda self: self.values[..., _core.DONE] != 0.0)


# -- the kernels (numba, over flat lanes) ----------------------------------------------------

@_jit.kernel(cache=True)
def _lowest_read(values, n_seg):
    """The lowest segment index the episode's next period reads (see the module's docstring)."""
    low = min(int(values[_sim.ROD_SEG]), int(values[_core.ACT_SEG]), n_seg - 1)
    return max(low, 0)


@_jit.kernel(cache=True)
def _periods(values_in, window_in, params, commands, values, window, rewards, rows, scratch, sample_window):
    """Every lane a control period: lane i's state (``values_in[i]``, ``window_in[i]``) through
    rollout.advance_period of ``commands[i]`` (m/s^2) under ``params[i]``, into ``values[i]``,
    ``window[i]``, ``rewards[i]`` and ``rows[i]`` (its outcomes so far). A lane already done is
    copied as it is, reward 0 (rollout.advance_envs)."""
    n_slots = scratch.shape[1]
    for i in range(values_in.shape[0]):
        state = values[i]
        state[:] = values_in[i]
        base = int(state[_BASE])
        if state[_core.DONE] != 0.0:
            window[i] = window_in[i]
            rewards[i] = 0.0
            _core.outcome_row(state[:_BASE], params[i], rows[i])
            continue
        scratch[:, base:base + WINDOW] = window_in[i]
        core_state = state[:_BASE]
        reward = _core.advance_period(core_state, params[i], scratch, commands[i], sample_window, rows[i])
        n_seg = int(core_state[_core.N_SEG])
        low = _lowest_read(core_state, n_seg)
        if n_seg - low > WINDOW or low + WINDOW > n_slots:
            # More segments than the window keeps (see the module's docstring): failed, as the core fails.
            core_state[_sim.ROD_FAILED] = 1.0
            core_state[_core.DONE] = 1.0
            core_state[_core.RETURN] = np.nan
            reward = np.nan
            low = base
        state[_BASE] = low
        window[i] = scratch[:, low:low + WINDOW]
        rewards[i] = reward
        _core.outcome_row(core_state, params[i], rows[i])


@_jit.kernel(cache=True)
def _starts(params, starts, steps, values, window, rows):
    """Every lane at the start of an episode (rollout.start_episode, commands through the limit
    rule): the actuator at rest at ``starts[i]`` (m), ``steps[i]`` periods."""
    for i in range(values.shape[0]):
        state = values[i]
        state[:] = 0.0
        _core.start_episode(state[:_BASE], params[i], starts[i], int(steps[i]), 0)
        window[i] = 0.0
        _core.outcome_row(state[:_BASE], params[i], rows[i])


# -- the FFI handlers ------------------------------------------------------------------------

# XLA_FFI_CallFrame as 64-bit words (x86-64): its extension_start, stage (an enum in the low half),
# and the argument and result lists' sizes and pointer arrays.
_FRAME_WORDS = 15
_EXTENSION, _STAGE, _N_ARGS, _ARGS, _N_RETS, _RETS = 1, 4, 7, 9, 12, 14
_STAGE_EXECUTE = 3
_METADATA_EXTENSION = 1
# XLA_FFI_Buffer as words: its data pointer, rank and dims pointer.
_DATA, _RANK, _DIMS = 3, 4, 5


@intrinsic
def _address(typingctx, value):
    """An integer address as a pointer (the call frame's fields are addresses, read as words)."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.voidptr))
    return types.voidptr(value), codegen


@_jit.kernel(cache=True)
def _answer_metadata(extension):
    """XLA asks a handler for the FFI version it was written against, once: fill in the
    XLA_FFI_Metadata behind the XLA_FFI_Metadata_Extension at ``extension`` (its pointer follows
    the extension's three words). XLA_FFI_Metadata as words: struct_size, api_version
    {struct_size, extension_start, major | minor << 32}, traits, state_type_id."""
    ext = carray(_address(extension), (4,), np.int64)
    meta = carray(_address(ext[3]), (6,), np.int64)
    meta[1] = 32  # XLA_FFI_Api_Version's struct size
    meta[2] = 0
    halves = carray(_address(ext[3]), (12,), np.int32)
    halves[6] = _FFI_MAJOR
    halves[7] = _FFI_MINOR
    meta[4] = 0  # no traits
    meta[5] = 0  # XLA_FFI_UNKNOWN_TYPE_ID: a stateless handler


@_jit.kernel(cache=True)
def _executes(words):
    """True for the call that runs the computation; answers XLA's metadata query (False)."""
    if words[_EXTENSION] != 0:
        ext = carray(_address(words[_EXTENSION]), (2,), np.int64)
        if (ext[1] & 0xFFFFFFFF) == _METADATA_EXTENSION:
            _answer_metadata(words[_EXTENSION])
        return False
    return (words[_STAGE] & 0xFFFFFFFF) == _STAGE_EXECUTE


@_jit.kernel(cache=True)
def _data(pointers, i):
    """The data address of buffer i of a call frame's argument or result list."""
    return carray(_address(pointers[i]), (6,), np.int64)[_DATA]


@_jit.kernel(cache=True)
def _lanes(pointers, i, trailing):
    """The lanes of buffer i: the product of its dimensions but the last ``trailing``."""
    words = carray(_address(pointers[i]), (6,), np.int64)
    rank = words[_RANK]
    n = 1
    if rank > trailing:
        dims = carray(_address(words[_DIMS]), (rank,), np.int64)
        for d in range(rank - trailing):
            n *= dims[d]
    return n


def _step_handler(frame):
    """XLA FFI handler: inputs values (..., VALUES_SIZE), window (..., 4, WINDOW), params (...,
    PARAMS_SIZE), commands (...); outputs values, window, rewards (...), rows (...,
    outcomes): :func:`_periods` over every lane."""
    words = carray(frame, (_FRAME_WORDS,), np.int64)
    if not _executes(words):
        return _address(0)
    args = carray(_address(words[_ARGS]), (words[_N_ARGS],), np.int64)
    rets = carray(_address(words[_RETS]), (words[_N_RETS],), np.int64)
    n = _lanes(args, 0, 1)
    values_in = carray(_address(_data(args, 0)), (n, VALUES_SIZE), np.float64)
    params = carray(_address(_data(args, 2)), (n, _core.PARAMS_SIZE), np.float64)
    # One scratch segment buffer and sample window for every lane: the longest episode's, the widest period's.
    steps, spp = 0, 0
    for i in range(n):
        steps = max(steps, int(values_in[i, _core.STEPS]))
        spp = max(spp, int(params[i, _core.P_SPP]))
    _periods(values_in,
             carray(_address(_data(args, 1)), (n, 4, WINDOW), np.float64),
             params,
             carray(_address(_data(args, 3)), (n,), np.float64),
             carray(_address(_data(rets, 0)), (n, VALUES_SIZE), np.float64),
             carray(_address(_data(rets, 1)), (n, 4, WINDOW), np.float64),
             carray(_address(_data(rets, 2)), (n,), np.float64),
             carray(_address(_data(rets, 3)), (n, _N_OUT), np.float64),
             np.empty((4, steps * MAX_PHASES + 1 + WINDOW)), np.empty((2, spp + 1)))
    return _address(0)


def _reset_handler(frame):
    """XLA FFI handler: inputs params (..., PARAMS_SIZE), starts (...), steps (...); outputs values,
    window, rows: :func:`_starts` over every lane."""
    words = carray(frame, (_FRAME_WORDS,), np.int64)
    if not _executes(words):
        return _address(0)
    args = carray(_address(words[_ARGS]), (words[_N_ARGS],), np.int64)
    rets = carray(_address(words[_RETS]), (words[_N_RETS],), np.int64)
    n = _lanes(args, 0, 1)
    params = carray(_address(_data(args, 0)), (n, _core.PARAMS_SIZE), np.float64)
    _starts(params, carray(_address(_data(args, 1)), (n,), np.float64),
            carray(_address(_data(args, 2)), (n,), np.int64),
            carray(_address(_data(rets, 0)), (n, VALUES_SIZE), np.float64),
            carray(_address(_data(rets, 1)), (n, 4, WINDOW), np.float64),
            carray(_address(_data(rets, 2)), (n, _N_OUT), np.float64))
    return _address(0)


#: The compiled handlers, kept alive for XLA, which holds only their addresses.
_HANDLERS: list = []
_lock = threading.Lock()


def _register() -> None:
    """Compile (or load from numba's cache) the handlers and register them with XLA, once a process."""
    if _HANDLERS:
        return
    with _lock:
        if _HANDLERS:
            return
        # The core's kernels (and this module's) must be numba's before the handlers compile.
        _jit.compile_kernels()
        signature = types.voidptr(types.voidptr)
        handlers = [numba.cfunc(signature, nopython=True, cache=True)(f) for f in (_step_handler, _reset_handler)]
        for name, handler in zip((_STEP_TARGET, _RESET_TARGET), handlers):
            jax.ffi.register_ffi_target(name, _capsule(handler.address), platform="cpu")
        _HANDLERS.extend(handlers)


def _capsule(address: int):
    # XLA takes a handler as a PyCapsule of its address (what jax.ffi.pycapsule builds from ctypes).
    return jax.ffi.pycapsule(ctypes.c_void_p(address))


def _float(x):
    return jnp.asarray(x, jnp.float64)


# -- the env functions (physics.jax_rollout's, on the numba core) ------------------------------

def reset(params, actuator_start, steps: int) -> NumbaState:
    """The episode's start (rollout.start_episode with commands): the rod at the params' x0 (m)
    and v0 (m/s), the actuator at rest at ``actuator_start`` (m), ``steps`` periods (a Python int:
    it sizes the core's segment buffer)."""
    _register()
    steps = int(steps)
    shapes = (jax.ShapeDtypeStruct((VALUES_SIZE,), jnp.float64),
              jax.ShapeDtypeStruct((4, WINDOW), jnp.float64),
              jax.ShapeDtypeStruct((_N_OUT,), jnp.float64))
    call = jax.ffi.ffi_call(_RESET_TARGET, shapes, vmap_method="broadcast_all")
    values, window, row = call(_float(params), _float(actuator_start), jnp.asarray(steps, jnp.int64))
    return NumbaState(values, window, row)


def step(state: NumbaState, params, command):
    """One control period (rollout.advance_period): ``command`` (m/s^2) through the limit rule,
    the rod to the period's end. Returns (state, reward in the reward's unit, done); a state
    already done is returned as it is, with reward 0; a failed simulation gives reward NaN and done."""
    _register()
    shapes = (jax.ShapeDtypeStruct((VALUES_SIZE,), jnp.float64),
              jax.ShapeDtypeStruct((4, WINDOW), jnp.float64),
              jax.ShapeDtypeStruct((), jnp.float64),
              jax.ShapeDtypeStruct((_N_OUT,), jnp.float64))
    call = jax.ffi.ffi_call(_STEP_TARGET, shapes, vmap_method="broadcast_all")
    values, window, reward, row = call(state.values, state.window, _float(params), _float(command))
    after = NumbaState(values, window, row)
    return after, reward, after.done


def outcomes(state: NumbaState, params) -> jax.Array:
    """The episode's outcomes so far (physics.outcomes.NAMES' order and units; rollout.outcome_row):
    NaN for a failed simulation."""
    return state.row
