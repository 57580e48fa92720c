"""Map-aided identification (`receiver.codebook`, SPEC §3.5): a window of chips names the map luminaire whose
schedule cycle holds it, anywhere in the cycle; never another map luminaire, never light the map does not hold.

The site is a 20 x 10 grid 1.2 m apart (`studies.sites.grid_site`), as regular as real ceilings: neighbours share
their x or y, so their lights share those bytes, and some windows differ between two luminaires in two bits only.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from arclight.loopback import site
from arclight.protocol.settings import Settings
from arclight.receiver.codebook import Codebook, luminaire_cycle, settings_from_map, unique_best
from arclight.receiver.fringes import CaptureDecode, LuminaireTrack, chip_frames
from arclight.studies.sites import grid_site, map_from_settings

BASE = replace(site()[0], rate=72_727, record="compact")
SITE = grid_site(replace(BASE, burst=1, chunk=6))  # 648-chip cycle: an ID field at most 216 chips after another
BOOK = Codebook(SITE)


def _windows(s: Settings, n: int) -> list[np.ndarray]:
    """Every window of n chips of the luminaire's light (each cyclic start of its cycle)."""
    chips, _ = luminaire_cycle(s)
    light = np.tile(chips, 2 + n // len(chips))
    return [light[p : p + n] for p in range(len(chips))]


def test_every_window_of_250_chips_names_its_luminaire():
    for s in SITE[::41]:  # 5 of the 200, each at every start of its cycle
        assert {BOOK.identify(w) for w in _windows(s, 254)} == {s.id}


def test_a_window_near_two_lights_names_neither():
    # the margin: a chip error or two must not turn one map luminaire's light into another's (counts per luminaire)
    assert unique_best(np.array([9, 0, 11])) == 1
    assert unique_best(np.array([7, 0, 11])) is None  # another within 8 chips (four bits)
    assert unique_best(np.array([1, 11, 11])) is None  # no exact match
    assert unique_best(np.array([0])) == 0 and unique_best(np.array([], dtype=int)) is None


def test_windows_of_a_grid_site_name_their_own_luminaire_or_nobody():
    for burst in (0, 1):
        s = replace(BASE, burst=burst, chunk=9)
        book = Codebook(grid_site(s))
        for t in grid_site(s)[::50]:
            assert {book.identify(w) for w in _windows(t, 224)} == {t.id, None}


def test_light_the_map_does_not_hold_is_not_named():
    lone = Codebook([replace(BASE, burst=0, chunk=9)])  # a map of one luminaire: nothing else to be told from
    neighbour = replace(BASE, burst=0, chunk=9, id=BASE.id + 1, gx=BASE.gx + 1200, mx=BASE.mx + 1200)
    assert {lone.identify(w) for w in _windows(neighbour, 150)} == {None}  # its header, height, radius alike
    assert {lone.identify(w) for w in _windows(replace(BASE, burst=0, chunk=9), 150)} > {None}
    reprovisioned = replace(SITE[0], id=SITE[0].id ^ 1024)  # one ID bit changed (to one not in the map), same place
    assert {BOOK.identify(w) for w in _windows(reprovisioned, 254)} == {None}


def test_the_window_must_show_every_bit_of_the_id():
    s = replace(BASE, burst=0, chunk=9)
    lone = Codebook([s])
    chips, fields = luminaire_cycle(s)
    assert (44 + 1, 44 + 31) in fields  # fragment 0's ID after PRE, SFD_L, HDR and SEQ: one chip of each bit
    assert lone.identify(chips[43:202]) == s.id  # 2 chips dropped at each end: chips 45..199 hold every ID bit
    assert lone.identify(chips[44:202]) is None  # from chip 46: the ID's first bit unseen


def test_a_window_with_a_wrong_bit_names_nobody():
    rng = np.random.default_rng(5)
    s = SITE[57]
    for w in _windows(s, 254)[::3]:
        k = int(rng.integers(20, 234))  # two chips wrong inside (a bit read the wrong way): exact matches only
        w = w.copy()
        w[k : k + 2] ^= 1
        assert BOOK.identify(w) is None


def test_wrong_chips_at_the_window_ends_are_dropped():
    s = SITE[57]
    for w in _windows(s, 270)[::25]:
        w = w.copy()
        w[[3, -5]] ^= 1  # partly exposed rows at both ends
        assert BOOK.identify(w) == s.id


def test_noise_is_not_named():
    rng = np.random.default_rng(6)
    manchester = (rng.integers(0, 2, (3000, 112))[:, :, None] == np.array([0, 1])).reshape(3000, 224)
    assert {BOOK.identify(w.astype(np.uint8)) for w in manchester} == {None}
    assert {BOOK.identify(rng.integers(0, 2, 300)) for _ in range(1000)} == {None}


def test_short_windows_are_not_trusted():
    s = SITE[3]
    assert BOOK.false_match(80, 0) > 1e-9  # 200 luminaires' 105 600 positions: 40 bits are too few
    assert {BOOK.identify(w) for w in _windows(s, 84)} == {None}


def test_the_map_gives_the_settings_provisioning_gave():
    lum_map = map_from_settings(SITE)
    got, skipped = settings_from_map(lum_map, 1, 6, "compact")
    assert skipped == [] and [g.location_record() for g in got] == [s.location_record() for s in SITE]
    assert [luminaire_cycle(g)[0].tolist() for g in got[:3]] == [luminaire_cycle(s)[0].tolist() for s in SITE[:3]]
    off = map_from_settings([replace(SITE[0], mz=SITE[0].mz + 5)])  # a compact record needs mz = gz
    assert settings_from_map(off, 1, 6, "compact") == ([], [str(SITE[0].id)])


@pytest.mark.parametrize("burst, start, n", [(0, 330, 230), (1, 100, 216)])
def test_a_track_takes_the_id_from_one_window_with_the_map(burst: int, start: int, n: int):
    s = replace(SITE[57], burst=burst, chunk=9)
    book = Codebook(grid_site(replace(BASE, burst=burst, chunk=9)))
    w = [int(c) for c in _windows(s, n)[start]]  # an ID field's bits, but no whole beacon or fragment 0
    frames = tuple(chip_frames(w))
    assert all(f.luminaire_id is None for f in frames)
    without, with_map = LuminaireTrack(), LuminaireTrack(codebook=book)
    for tr in (without, with_map):
        tr.add(CaptureDecode(frames, len(w), tuple(w)))
    assert without.luminaire_id is None
    assert with_map.luminaire_id == s.id and with_map.map_ids == 1


def test_rendered_captures_of_a_far_luminaire_are_named_with_the_map():
    # the image receiver end to end: an R = 15 cm luminaire 2.9 m away (321 rows, about 230 chips a window)
    from arclight.camera import preset
    from arclight.capture.render import Exposure, Scene, SceneLuminaire, render
    from arclight.capture.session import receive
    from arclight.light.waveform import transmission_waveform
    from arclight.receiver.image.pipeline import ImageReceiver, ReceiverParams

    s = replace(SITE[0], rate=72_727)
    lum = map_from_settings([s])[str(s.id)]
    cam = preset("s2")
    scene = Scene((SceneLuminaire(lum, transmission_waveform(s)),))
    rng = np.random.default_rng(3)
    schedule = (1, 6, 72_727, "compact")
    named = {None: [], "map": []}
    for _ in range(5):
        r = render(cam, scene, np.eye(3), lum.centre_m - np.array([0, 0, 2.9]), Exposure(rng.uniform(0, 1), 10e-6),
                   rng)
        for key, book in ((None, None), ("map", BOOK)):
            rx = receive(cam, [r], ImageReceiver(ReceiverParams(schedule=schedule, codebook=book)))
            named[key].append(rx.tracks[0].beacon_id)
    assert named["map"] == [s.id] * 5
    assert named[None].count(None) == 1 and set(named[None]) == {s.id, None}  # the 5th held no whole beacon


def test_decode_and_locate_build_the_codebook_from_map_and_schedule():
    lum_map = map_from_settings(SITE)
    book = Codebook.for_site(lum_map, (1, 6, 72_727, "compact"))
    assert len(book) == 200 and BOOK.identify(_windows(SITE[9], 254)[0]) == book.identify(_windows(SITE[9], 254)[0])
    assert Codebook.for_site(lum_map, None) is None and Codebook.for_site(None, (1, 6, 72_727, "compact")) is None
    assert Codebook.for_site(lum_map, (255, 2, 50_000, "full")) is None  # long bursts: their beacons name any one


def test_long_bursts_are_left_to_their_beacons():
    book = Codebook([replace(SITE[0], burst=255, chunk=2), SITE[1]])
    assert book.ids == [SITE[1].id] and book.skipped == [str(SITE[0].id)]
