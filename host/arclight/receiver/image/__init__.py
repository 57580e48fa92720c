"""The image receiver: captures (images + camera + timing) -> luminaire observations, one stage per module.

load (file -> linear image) -> regions (luminaire blobs) -> fringe (per-row signal) -> the 1-D fringe
decoder (`receiver.fringes`) -> outline (rim points) -> patterns (G', M' from the space-time strips) ->
frequency (frequency beacons) -> pipeline (tracks over captures -> `Observations`).
"""
