"""The camera's side of the light: how a rolling shutter samples a luminaire's waveform into image rows."""
