"""The luminaire board seen from the host: the pin map, the simulated board and a URL-style port opener.

`open_port("sim://")`, `open_port("/dev/ttyUSB0")` and `open_port("loop://")` all return a pyserial port,
so tests drive the simulated board exactly as a user drives a real one.
"""

from arclight.board.ports import open_port
from arclight.board.simboard import PinWaveform, SimBoard, SimBoardError

__all__ = ["PinWaveform", "SimBoard", "SimBoardError", "open_port"]
