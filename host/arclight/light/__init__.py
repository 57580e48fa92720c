"""The light a luminaire emits: channel waveforms from the firmware (recorded) or the protocol reference."""
