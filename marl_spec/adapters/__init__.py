"""Games from other libraries as games of marl_spec's protocol.

- ``openspiel``: ``from_openspiel`` turns an OpenSpiel (pyspiel) game into one, and
  ``assert_markov`` checks that its snapshot keys are Markov (pyspiel is the ``openspiel`` extra,
  imported only when a game is made).

A PettingZoo parallel env that can be deep-copied needs no adapter here:
``marl_spec.markov.adapters.DeepCopyAdapter`` supplies ``snapshot`` / ``restore``.
"""

from __future__ import annotations

from .openspiel import OpenSpielGame, assert_markov, from_openspiel, observation_key

__all__ = ["OpenSpielGame", "assert_markov", "from_openspiel", "observation_key"]
