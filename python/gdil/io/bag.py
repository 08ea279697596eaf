"""``gdil.io.bag``: the generic bag reader and writer, re-exported from :mod:`gdil.bags.bag`.

The bag code moved down to :mod:`gdil.bags` (below ``learn``, so that teaching
recordings and camera frames read bags the same way); these names stay importable here.
"""

from __future__ import annotations

from ..bags.bag import STORAGES, Bag, BagError, BagWriter, Message, Topic, open_bag, stamp_ns

__all__ = ["STORAGES", "Bag", "BagError", "BagWriter", "Message", "Topic", "open_bag", "stamp_ns"]
