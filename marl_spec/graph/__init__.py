"""Abstract graphs (Ch. 5) and product abstract graphs (§6.4.2)."""

from .abstract import AbstractGraph, SafeSet, abstract_graph
from .product import EdgeMonitor, EdgeStatus, ProductGraph, product_graph

__all__ = ["AbstractGraph", "SafeSet", "abstract_graph", "ProductGraph", "product_graph", "EdgeMonitor", "EdgeStatus"]
