"""arclight protocol v1 (protocol/SPEC.md): the reference implementation the test vectors come from.

One module per concept: `crc`, `manchester` (line code), `frames` (delimiters, short beacons, long frames),
`record` (location record and fragments), `schedule` (what the luminaire sends, dimming, patterns),
`settings` (settings, EEPROM slots), `console` (serial provisioning), `gopa` (landmark codes),
`decoder` (chips or sampled waveforms back to frames and records).
"""

VERSION = 1
F_CPU = 16_000_000
