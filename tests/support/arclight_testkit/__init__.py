"""Test and bench support for the simulated luminaire board (not part of the product package).

Installed in the project's .venv by `make setup` (`pip install -e tests/support`), so tests/ and bench/*.py
import it the same way: `from arclight_testkit.console import ConsoleClient`.

- `arclight_testkit.eeprom`: EEPROM images (settings in a slot, the board serial number);
- `arclight_testkit.edges`: the recorded light against the reference (edges, levels per window, pauses);
- `arclight_testkit.console`: console clients, the fuzz generator and the paste judge;
- `arclight_testkit.faults`: faults on a serial line (`FaultyPort`: dropped and garbled bytes, unplugs,
  swallowed lines, resets during SAVE) for the commissioning tests and benchmark S6.
"""
