"""The one compatibility shim between Brax 0.14.2 and jax >= 0.10.

Brax 0.14.2's PPO (``brax.training.agents.ppo.train``) calls ``jax.device_put_replicated``, which
jax 0.10 removed (accessing it raises AttributeError "jax.device_put_replicated is deprecated";
google/brax issue 671). ``install()`` puts back a drop-in replacement: ``device_put`` of a copy
stacked along a new leading axis, sharded over that axis across the devices (NamedSharding), which
is what the pmapped training step expects. Idempotent; does nothing on a jax that still has the
function. Import and call it before ``ppo.train``; nothing else in the project patches jax.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def device_put_replicated(x: Any, devices: Sequence[jax.Device]) -> Any:
    """Replicate pytree ``x`` over ``devices``: every leaf gets a leading axis of len(devices).

    Args:
      x: a pytree of arrays (any shapes).
      devices: the target devices (e.g. ``jax.local_devices()[:n]``).
    Returns:
      the pytree with leaves of shape (len(devices), *leaf.shape), one slice per device, strongly
      typed (a weakly typed leaf comes back with its dtype, not weak).
    """
    devices = list(devices)
    # The mesh axis is named "i", as Brax's pmap axis (``_PMAP_AXIS_NAME`` of its agents): on
    # jax >= 0.10 pmap runs as a jit over a mesh named after its axis, and its outputs carry
    # that mesh. A state put on another mesh has other shardings than the step's own outputs,
    # and the pmapped training epoch compiled twice (first call, then every later one).
    sharding = NamedSharding(Mesh(np.array(devices), ("i",)), PartitionSpec("i"))

    def put(leaf: Any) -> jax.Array:
        leaf = jnp.asarray(leaf)
        # Strong types, for the same reason: the pmapped step returns strongly typed leaves,
        # and a weakly typed leaf of the first state (Brax's PPO state has one) is another
        # input type on the first call than on the later ones.
        stacked = jnp.stack([jnp.asarray(leaf, leaf.dtype)] * len(devices))
        return jax.device_put(stacked, sharding)

    return jax.tree_util.tree_map(put, x)


def install() -> None:
    """Make ``jax.device_put_replicated`` available again (only where jax lacks it)."""
    try:
        jax.device_put_replicated  # noqa: B018 - probing the attribute is the point
    except AttributeError:
        jax.device_put_replicated = device_put_replicated
