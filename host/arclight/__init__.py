"""arclight: open end-to-end visible light positioning.

Data flows one way: protocol -> firmware -> light -> camera -> receiver -> positioning.
"""

__version__ = "0.1.0"
PROTOCOL_VERSION = 1
