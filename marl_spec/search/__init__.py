"""HIGHNASHSEARCH (Alg. 3): prioritized enumeration (Alg. 4) and verification (Alg. 6)."""

from .driver import SearchConfig, SearchResult, high_nash_search, validate_search_arguments

__all__ = ["high_nash_search", "SearchConfig", "SearchResult", "validate_search_arguments"]
