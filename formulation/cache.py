"""A bounded cache of objects that are expensive to build and cheap to keep for a while (CasADi
Functions, solvers): one per key, the least recently used dropped first beyond ``size``. A
sweep over many model structures or parameter directions must not grow a process without bound
(each residual or set of Functions holds compiled graphs of a few MB)."""

from __future__ import annotations

from collections import OrderedDict
from typing import Callable, Generic, Hashable, TypeVar

V = TypeVar("V")


class BoundedCache(Generic[V]):
    """``get(key, build)``: the object under key, built by ``build()`` on a miss."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._items: OrderedDict[Hashable, V] = OrderedDict()

    def get(self, key: Hashable, build: Callable[[], V]) -> V:
        if key in self._items:
            self._items.move_to_end(key)
            return self._items[key]
        value = self._items[key] = build()
        while len(self._items) > self.size:
            self._items.popitem(last=False)
        return value

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key: Hashable) -> bool:
        return key in self._items
