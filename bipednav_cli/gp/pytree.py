"""Registering the GP's frozen dataclasses as pytrees whose structure names their type.

`jax.tree_util.register_dataclass` would be the obvious tool, but in the JAX this project runs
(0.10.x) the structures of two *different* registered dataclasses with the same number of data
fields and equal static fields compare equal (`Sum(RBF, NN)` and `Product(RBF, NN)`, or `RBF`
and any other two-leaf kernel), while their hashes differ. JAX's compiled-function caches find
an entry by a few bits of the hash and then by `==`, so once two such structures land in the
same probe group a jitted function silently runs the other kernel's executable: which pairs do
depends on type hashes (addresses), hence on what the process did before. Custom pytree nodes
compare their Python type, so `pytree_dataclass` registers through `register_pytree_with_keys`
with the same leaves, order, key paths (`GetAttrKey(field)`) and static data that
`register_dataclass` gives.
"""

from __future__ import annotations

import dataclasses
from typing import TypeVar

import jax
from jax.tree_util import GetAttrKey

T = TypeVar("T")


def pytree_dataclass(cls: type[T]) -> type[T]:
    """Register dataclass `cls` as a pytree node: leaves are its fields in declaration order,
    fields with metadata `static=True` are static (part of the structure, compared by `==`).

    Structure(a) == structure(b) requires type(a) is type(b), equal static fields and equal
    child structures; unflattening calls `cls(**fields)` as `register_dataclass` does."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls.__name__} is not a dataclass")
    fields = [f for f in dataclasses.fields(cls) if f.init]
    data = tuple(f.name for f in fields if not f.metadata.get("static", False))
    meta = tuple(f.name for f in fields if f.metadata.get("static", False))
    keys = tuple(GetAttrKey(name) for name in data)

    def flatten(obj):
        return tuple(getattr(obj, name) for name in data), tuple(getattr(obj, name) for name in meta)

    def flatten_with_keys(obj):
        children, aux = flatten(obj)
        return tuple(zip(keys, children)), aux

    def unflatten(aux, children):
        return cls(**dict(zip(meta, aux)), **dict(zip(data, children)))

    jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
    return cls
