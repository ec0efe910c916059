"""Scale-out: the leading run/trial axis of batched work sharded over every device, and
``jax.distributed`` for several hosts.

One host: nothing to do; ``jax.devices()`` are all used (set
``XLA_FLAGS=--xla_force_host_platform_device_count=N`` to split a CPU into N devices).

Several hosts: start the same command on every host, with the same config and output folder on
a shared file system, and tell each its place::

    spcoa run configs/sigverse_v2.toml --out /shared/run \\
        --set distributed.num_processes=4 --set distributed.coordinator=host0:1234 \\
        --set distributed.process_id=$RANK

(``process_id = -1`` lets JAX read it from a cluster environment such as SLURM.) Every process
runs the same program: batched arrays are sharded over the devices of all hosts, host work
(speech segmentation) is repeated on each, and only process 0 writes the result folder.
"""

from __future__ import annotations

import jax

from spcoa_jax.experiments.config import Config

_initialized = False


def initialize(config: Config) -> None:
    """``jax.distributed.initialize`` once, when the config asks for several processes."""
    global _initialized
    d = config.distributed
    if d.num_processes == 1 or _initialized:
        return
    kwargs = {"num_processes": d.num_processes}
    if d.coordinator:
        kwargs["coordinator_address"] = d.coordinator
    if d.process_id >= 0:
        kwargs["process_id"] = d.process_id
    jax.distributed.initialize(**kwargs)
    _initialized = True


def several_processes() -> bool:
    return jax.process_count() > 1


def is_writer() -> bool:
    """Only process 0 writes results."""
    return jax.process_index() == 0
