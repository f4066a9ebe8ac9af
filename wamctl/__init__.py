"""wamctl: a Python driver and control stack for the Barrett WAM arm and BarrettHand BH8-280.

Layers, imports pointing down only: ``errors`` → ``puck`` (the protocol, pure) → ``bus``
(transport, dispatcher) → ``devices`` → ``robot`` → ``dynamics``/``control`` → daemons → ``cli``.
"""

__version__ = "0.1.0"
