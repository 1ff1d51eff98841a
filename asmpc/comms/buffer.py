"""The receiver buffer of thesis §4.6: received samples kept ordered by the time they refer to."""

from __future__ import annotations

import bisect


class ReceiverBuffer:
    """Per-sender lists of (stamp [s], payload), sorted by stamp (a late packet is inserted in
    place). :meth:`latest` hands over the newest sample not after a time and drops the older ones;
    a sample older than the one last handed over is stale and refused."""

    def __init__(self):
        self._data: dict[str, list[tuple[float, object]]] = {}
        self._used: dict[str, float] = {}

    def push(self, src: str, stamp_s: float, payload) -> bool:
        """Insert a sample; False (dropped) when it is not newer than the last one handed over."""
        if stamp_s <= self._used.get(src, -float("inf")):
            return False
        lst = self._data.setdefault(src, [])
        keys = [s for s, _ in lst]
        i = bisect.bisect_right(keys, stamp_s)
        if i and keys[i - 1] == stamp_s:
            return False                              # a duplicate of a sample already held
        lst.insert(i, (stamp_s, payload))
        return True

    def latest(self, src: str, t_now_s: float = float("inf")):
        """(stamp, payload) of the newest sample from ``src`` with stamp ≤ t_now_s, or None;
        it and every older sample leave the buffer."""
        lst = self._data.get(src, [])
        i = bisect.bisect_right([s for s, _ in lst], t_now_s + 1e-12)
        if not i:
            return None
        item = lst[i - 1]
        del lst[:i]
        self._used[src] = item[0]
        return item

    def __len__(self) -> int:
        return sum(len(v) for v in self._data.values())

    def stamps(self, src: str) -> list[float]:
        return [s for s, _ in self._data.get(src, [])]
