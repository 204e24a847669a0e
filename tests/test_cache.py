"""formulation.cache.BoundedCache: built once per key, least recently used dropped first."""

from formulation.cache import BoundedCache


def test_builds_once_and_drops_the_least_recently_used():
    built = []

    def build(key):
        def make():
            built.append(key)
            return object()
        return make

    cache = BoundedCache(2)
    a = cache.get("a", build("a"))
    b = cache.get("b", build("b"))
    assert cache.get("a", build("a")) is a and built == ["a", "b"]  # a hit, now the newest
    cache.get("c", build("c"))  # over the bound: b goes
    assert len(cache) == 2 and "a" in cache and "b" not in cache and "c" in cache
    assert cache.get("b", build("b")) is not b and built == ["a", "b", "c", "b"]
