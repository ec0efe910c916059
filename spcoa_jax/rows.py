"""Rows of independent work (chains, trials, MCL runs) on every device, each row computed by the
same program whatever the number of devices.

That last part is what makes a seed's numbers identical on 1 and on N devices. XLA's code for a
vmapped batch depends on the batch's size, and a batch split over N devices is N smaller
batches: the results then differ in their last bits, which a particle filter (global
localization especially) amplifies into different runs. So rows are always vmapped in chunks of
one fixed size, each device runs its chunks one after another (``lax.map``), and the devices
split the chunks (``shard_map`` over a one-axis ``Mesh``). Independent runs (trials, seeds,
test runs) use :func:`row_width`, fixed per backend, so a run's numbers are also the same
whatever ``--seeds`` or ``experiment.batch`` put beside it; a row's result does not depend on
its place in a chunk.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def row_width() -> int:
    """The chunk of independent runs: 1 on CPU, where a run's particle axis already fills the
    cores (4 runs vmapped took as long as 4 one after another), 8 on an accelerator, which a
    single run of 1,000 particles leaves idle. Fixed, because the width is part of a run's
    numbers."""
    return 1 if jax.default_backend() == "cpu" else 8


def run_rows(fn, *args, chunk: int, shared=(), **static):
    """``fn(*row, *shared, **static)`` for every row of ``args`` (the leading axis of every
    leaf), as numpy on the host.

    The rows are padded with copies of the last one to a multiple of ``chunk`` × devices (the
    padding is dropped from the result). ``shared`` arguments are the same for every row
    (replicated, not sharded); ``static`` keyword arguments are hashable settings that select
    compiled code.
    """
    n = jax.tree.leaves(args)[0].shape[0]
    devices = jax.devices()
    extra = -n % (chunk * len(devices))
    args = jax.tree.map(lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], extra, 0)]) if extra
                        else jnp.asarray(a), args)
    mesh = Mesh(np.array(devices), ("rows",))
    args = jax.device_put(args, NamedSharding(mesh, PartitionSpec("rows")))
    out = _program(fn, chunk, tuple(sorted(static.items())), mesh)(args, tuple(shared))
    if jax.process_count() > 1:
        out = multihost_utils.process_allgather(out, tiled=True)
    return jax.tree.map(lambda a: np.asarray(a)[:n], out)


@functools.lru_cache(maxsize=None)
def _program(fn, chunk: int, static: tuple, mesh: Mesh):
    """The jitted program of :func:`run_rows`, built once per function, chunk, settings and
    mesh, so the batches of a sweep reuse one compilation."""
    row = functools.partial(fn, **dict(static))

    def per_device(args, shared):
        return jax.lax.map(lambda r: row(*r, *shared), args,
                           batch_size=chunk if chunk > 1 else None)

    # check_vma=False: the rows never communicate, and MCL's scan carries mix values that vary
    # across devices with constants that do not, which the check would reject.
    return jax.jit(jax.shard_map(per_device, mesh=mesh,
                                 in_specs=(PartitionSpec("rows"), PartitionSpec()),
                                 out_specs=PartitionSpec("rows"), check_vma=False))
