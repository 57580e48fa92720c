"""Stage 6, patterns: G' from the lit strips of rendered long exposures, for thin lamps too, and none without strips."""

import numpy as np
import pytest

from arclight.camera import preset
from arclight.camera.presets import LONG_EXPOSURE_S
from arclight.capture.render import Exposure, Scene, SceneLuminaire, render
from arclight.capture.session import receive
from arclight.capture.shape import plain_disc
from arclight.commands.render import pose_from_args
from arclight.geometry.conics import conic_matrix, fit_conic
from arclight.light.waveform import transmission_waveform
from arclight.loopback import site
from arclight.positioning.map import Luminaire
from arclight.studies.scenes import s1_sample
from arclight.studies.sites import map_from_settings


def _s1_long_exposure(index: int, shape=None):  # noqa: ANN001, ANN202 - LuminaireShape | None
    """One long exposure of S1-image pose `index` (seed 11, the integrity study's poses): the camera, the
    rendered capture and the truth of the luminaires in view by ID."""
    cam = preset("s1")
    pose = s1_sample(11, index)
    sent = list(site())
    lum_map = map_from_settings(sent)
    lums = tuple(SceneLuminaire(lum_map[str(s.id)], transmission_waveform(s)) if shape is None
                 else SceneLuminaire(lum_map[str(s.id)], None, shape) for s in sent)
    r = render(cam, Scene(lums), pose.R_c_w, pose.t_c_w, Exposure(0.3, LONG_EXPOSURE_S, 1.5e-3),
               np.random.default_rng([11, index, 7]))
    return cam, r, {str(d["id"]): d for d in r.truth if d["in_view"]}


def _track_of(rx, truth: dict):  # noqa: ANN001, ANN202 - ImageReceiver, Track
    return min(rx.tracks, key=lambda tr: float(np.linalg.norm(tr.centroid_px - truth["G_px"])))


def test_thin_lamps_strips_give_g_prime_within_half_a_pixel():
    """S1-image pose 3: luminaires 102 and 104 are 14 and 12 px across their minor axes (semi-axes 7.2 x 15.7
    and 5.9 x 14.9 px). The threshold detector found no G' for either in any of the pose's 3 long exposures
    (it kept 6-10 pixels over 1.5 x the body); the model fit finds both within 0.15 px."""
    cam, r, truth = _s1_long_exposure(3)
    rx = receive(cam, [r])
    for lid in ("102", "104"):
        g = _track_of(rx, truth[lid]).patterns.centre()
        assert g is not None, lid
        assert np.linalg.norm(g - truth[lid]["G_px"]) < 0.5, lid


def test_a_lamp_without_strips_gives_no_g_prime():
    """A plain diffuser disc (no strips): the fit finds nothing it is confident of, so no G' is reported."""
    cam, r, truth = _s1_long_exposure(3, shape=plain_disc(glow=0.02, glow_width=0.08))
    for d in truth.values():
        if d["whole"]:
            assert _track_of(receive(cam, [r]), d).patterns.centre() is None


@pytest.mark.parametrize("tilt_deg", [0.0, 50.0])
def test_frame_angle_reads_the_luminaires_right_angle_through_perspective(tilt_deg):
    """Two radii 90 deg apart on a disc, seen obliquely: their image lines are not perpendicular, but the angle
    read back through the rim conic is 90 deg (and 45 for radii 45 deg apart)."""
    from arclight.receiver.image.patterns import frame_angle_deg

    cam = preset("s2")
    lum = Luminaire("1", np.array([0.3, 0.2, 2.5]), 0.15)
    R, t = pose_from_args(np.array([0.0, 0.0, 0.5]), tilt_deg, 20.0)
    rim = cam.project(lum.rim(np.linspace(0, 2 * np.pi, 64, endpoint=False)), R, t)
    C = conic_matrix(fit_conic(rim))
    g = cam.project(lum.centre_m[None], R, t)[0]
    u, v, _ = lum.axes
    for b_dir, want in ((v, 90.0), ((u + v) / np.sqrt(2), 45.0)):
        ends = cam.project(np.array([lum.centre_m + lum.radius_m * u, lum.centre_m + lum.radius_m * b_dir]), R, t)
        t1, t2 = (float(np.arctan2(e[1] - g[1], e[0] - g[0])) for e in ends)
        assert frame_angle_deg(C, g, t1, t2) == pytest.approx(want, abs=0.05)
