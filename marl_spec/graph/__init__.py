"""Abstract graphs (Ch. 5) and product abstract graphs (§6.4.2)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_face

if TYPE_CHECKING:
    from .abstract import AbstractGraph, SafeSet, abstract_graph
    from .product import EdgeMonitor, EdgeStatus, ProductGraph, product_graph

__all__ = ["AbstractGraph", "SafeSet", "abstract_graph", "ProductGraph", "product_graph", "EdgeMonitor", "EdgeStatus"]

__getattr__, __dir__ = lazy_face(__name__, {
    **dict.fromkeys(["AbstractGraph", "SafeSet", "abstract_graph"], ".abstract"),
    **dict.fromkeys(["EdgeMonitor", "EdgeStatus", "ProductGraph", "product_graph"], ".product"),
})
