"""A phone that turns during its readout: the renderer's per-row pose, the receiver's gyroscope correction
(`receiver.image.motion`), and what `locate` makes of hand-held captures."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from arclight import cli
from arclight.camera import preset
from arclight.capture.render import Exposure, Motion, Scene, SceneLuminaire, render
from arclight.capture.session import CapturePlan, Hand, as_captures, capture_session
from arclight.commands.imaging import correct_turns
from arclight.commands.render import build_scene, pose_from_args
from arclight.positioning import locate_checked
from arclight.positioning.integrity import IMAGE_PARAMS
from arclight.positioning.map import Luminaire
from arclight.receiver.image.motion import HeldTurn, capture_rims, derotate
from arclight.receiver.image.pipeline import ImageReceiver, ReceiverParams
from arclight.studies.sites import S2_SCHEDULE

CAM = preset("s2")
POSE = (np.array([0.9, 0.9, 1.3]), 15.0)


def _lamp_centroid(img: np.ndarray) -> np.ndarray:
    """Intensity-weighted centre (x, y) of the bright pixels."""
    w = np.where(img > 60, img.astype(float), 0.0)
    ys, xs = np.indices(img.shape)
    return np.array([(w * xs).sum(), (w * ys).sum()]) / w.sum()


def test_a_panning_camera_sees_a_lamp_where_its_rows_pose_puts_it() -> None:
    """A lamp near the top of the frame is read 12 ms before the middle row: panning at 20 deg/s moves it by
    what the pose 12 ms earlier projects, while the capture's pose (the truth) stays the middle row's."""
    lamp = Luminaire("1", np.array([0.0, -0.9, 2.5]), 0.05, np.array([0.0, 0.0, -1.0]), np.array([0.0, -0.85, 2.5]))
    scene = Scene((SceneLuminaire(lamp),), ambient_e_per_s=0.0)
    R, t = np.eye(3), np.zeros(3)
    exp = Exposure(0.0, 10e-6, 1.0)
    motion = Motion((0.0, np.radians(20.0), 0.0))
    still = render(CAM, scene, R, t, exp, np.random.default_rng(1))
    moving = render(CAM, scene, R, t, exp, np.random.default_rng(1), motion=motion)
    c0, c1 = _lamp_centroid(still.image), _lamp_centroid(moving.image)
    dt = CAM.shutter.from_middle_s(np.array([c0[1]]), CAM.height_px)[0]
    Rs, ts = motion.poses(R, t, np.array([dt]))
    expected = CAM.project(lamp.centre_m[None], Rs[0], ts[0])[0] - CAM.project(lamp.centre_m[None], R, t)[0]
    assert dt < -10e-3 and abs(expected[0]) > 10  # the premise: read well before the middle row, >10 px away
    assert np.allclose(c1 - c0, expected, atol=0.3), (c1 - c0, expected)
    assert moving.truth[0]["G_px"] == still.truth[0]["G_px"]


def test_derotate_puts_points_where_the_middle_rows_orientation_sees_them() -> None:
    """Points each seen from their own row's orientation (a turning camera) -> the reference orientation's."""
    rng = np.random.default_rng(4)
    P = np.column_stack([rng.uniform(-1, 1, 50), rng.uniform(-0.8, 0.8, 50), np.full(50, 2.0)])
    omega = np.radians([8.0, -5.0, 12.0])
    motion = Motion(tuple(omega))
    R, t = np.eye(3), np.zeros(3)
    ref = CAM.project(P, R, t)
    seen = np.empty_like(ref)
    for _ in range(3):  # a point's row depends on where it is seen: fixed-point iteration
        dt = CAM.shutter.from_middle_s(ref[:, 1] if _ == 0 else seen[:, 1], CAM.height_px)
        Rs, ts = motion.poses(R, t, dt)
        seen = np.array([CAM.project(p[None], Ri, ti)[0] for p, Ri, ti in zip(P, Rs, ts, strict=True)])
    assert np.abs(seen - ref).max() > 5  # the premise: the turn moves points by pixels
    assert np.abs(derotate(CAM, seen, seen[:, 1], HeldTurn(omega)) - ref).max() < 0.02
    assert np.abs(derotate(CAM, seen, seen[:, 1], HeldTurn(-omega)) - ref).max() > 5  # the sign matters


def test_a_gyroscopes_samples_give_the_turn_a_tremor_makes_within_the_readout() -> None:
    """SampledTurn integrates 400 Hz samples of a 10 Hz tremor to within 0.5 % of its own turn over +-15 ms
    (the middle row's rate held is 48 % off there), and a constant rate's samples to the held turn."""
    from arclight.capture.render import Tremor
    from arclight.receiver.image.motion import SampledTurn

    tremor = Tremor(np.full((3, 1), 10.0), np.array([[0.3], [1.1], [2.0]]), np.full((3, 1), np.radians(0.1)))
    times = np.arange(-0.03, 0.03, 1 / 400)
    dt = np.linspace(-0.015, 0.015, 7)
    true = tremor.orientation(dt) - tremor.orientation(np.zeros(1))
    sampled = SampledTurn(times, tremor.rate(times), 0.0)(dt)
    held = HeldTurn(tremor.rate(np.zeros(1))[0])(dt)
    scale = np.abs(true).max()
    assert np.abs(sampled - true).max() < 0.005 * scale and np.abs(held - true).max() > 0.3 * scale
    w = np.array([0.1, -0.2, 0.05])
    assert np.allclose(SampledTurn(times, np.tile(w, (len(times), 1)), 0.0)(dt), HeldTurn(w)(dt), atol=1e-12)


def _s2_session(hand: Hand | None, seed: int, lum_map=None) -> tuple:  # noqa: ANN001
    """S2's captures at POSE (2 pairs, 6 fringe captures) held by `hand`, received: (receiver, captures, map, t)."""
    rng = np.random.default_rng([seed, 7])
    scene, site_map = build_scene("s2", 50, None, rng)
    R, t = pose_from_args(*POSE, 0.0)
    rendered = capture_session(CAM, scene, R, t, CapturePlan(pairs=2, singles=6), rng, hand=hand)
    caps = as_captures(CAM, rendered)
    rx = ImageReceiver(ReceiverParams(schedule=S2_SCHEDULE))
    for c in caps:
        rx.add(c)
    return rx, caps, rendered, lum_map or site_map, t


def _checked(obs, lum_map):  # noqa: ANN001, ANN202 - Fix
    return locate_checked("ml", obs, lum_map, IMAGE_PARAMS)


def test_a_walking_phone_moves_between_captures_through_the_sessions_pose() -> None:
    """`Hand(speed_mps)` gliding (no gait): one heading a session, each capture at its own position (its middle
    row's mid-exposure: a frame's 1.7 cm apart at 0.5 m/s), the session's pose passed at its middle, and each long
    exposure's lamps where its own position projects them: they moved between the captures, not only during a
    readout."""
    rx, _, rendered, lum_map, t = _s2_session(Hand(0.0, 0.5, bob_m=0.0, surge=0.0, sway_m=0.0), 2)
    C = np.array([r.t_c_w for r in rendered])
    steps = np.diff(C, axis=0)
    t_ref = np.array([r.exposure.t0_s + r.exposure.exposure_s / 2 for r in rendered])
    assert np.allclose(np.linalg.norm(steps, axis=1), 0.5 * np.diff(t_ref), rtol=1e-9)
    heading = steps / np.linalg.norm(steps, axis=1)[:, None]
    assert np.allclose(heading, heading[0]) and np.all(steps[:, 2] == 0)
    assert np.linalg.norm(C[len(C) // 2 - 1] + C[len(C) // 2] - 2 * t) < 0.005  # the middle captures about t
    R, v = rendered[0].R_c_w, steps[0] / np.diff(t_ref)[0]
    rims = {(r.luminaire_id, r.capture): r.centre_px for r in capture_rims(rx)}
    assert sorted({k for _, k in rims}) == [0, 2]

    def projected(g: np.ndarray, k: int) -> np.ndarray:  # seen from where the phone was when its row was read
        dt = CAM.shutter.from_middle_s(rims[(lid, k)][1:], CAM.height_px)[0]
        return CAM.project(g[None], R, C[k] + v * dt)[0]

    both = {i for i, k in rims if k == 0} & {i for i, k in rims if k == 2}
    assert len(both) >= 3, rims.keys()
    for lid in both:
        g = lum_map.luminaires[lid].centre_m
        seen, moved = rims[(lid, 2)] - rims[(lid, 0)], projected(g, 2) - projected(g, 0)
        assert np.linalg.norm(moved) > 50 and np.linalg.norm(seen - moved) < 0.2, (lid, seen, moved)


def test_a_walkers_gait_moves_the_phone_and_its_accelerometer_follows() -> None:
    """A walk with a gait (`Gait`): each capture's position is the steady walk's plus the gait's offset, its
    velocity and acceleration the derivatives of that way (finite differences), and the accelerometer's samples
    (camera frame, gravity removed) cover the burst end to end and integrate (`Inertial`) to the velocity's
    and position's changes but for their noise and bias (a glide's samples: noise and bias alone)."""
    from arclight.positioning.walk import Inertial, Walk

    cam, scene = preset("s3"), Scene(())  # no luminaire: only the motion's truth and the samples matter
    R, t = pose_from_args(np.array([1.0, 1.0, 1.2]), 0, 0.0)
    hand = Hand(0.0, 1.2)
    rendered = capture_session(cam, scene, R, t, CapturePlan(pairs=4, singles=8), np.random.default_rng(7),
                               hand=hand)
    C = np.array([r.t_c_w for r in rendered])
    times = np.array([r.exposure.t0_s + cam.shutter.middle_start_s(cam.height_px) + r.exposure.exposure_s / 2
                      for r in rendered])
    v = np.array([r.motion.velocity_mps for r in rendered])
    a = np.array([r.motion.accel_mps2 for r in rendered])
    steady = np.diff(C, axis=0) / np.diff(times)[:, None]
    assert np.ptp(v[:, 2]) > 0.1 and np.ptp(np.linalg.norm(v[:, :2], axis=1)) > 0.05  # it bobs and surges
    mid = 0.5 * (v[1:] + v[:-1]) - np.diff(a, axis=0) / 12 * np.diff(times)[:, None]  # the mean over each step
    assert np.allclose(steady, mid, atol=2e-4), (steady - mid)
    assert np.allclose(np.diff(v, axis=0) / np.diff(times)[:, None], 0.5 * (a[1:] + a[:-1]), atol=0.2)
    samples = [r.linear_accel_samples for r in rendered]
    assert all(s is not None and s.shape[1] == 4 for s in samples)
    inertial = Inertial.of_samples(samples, rendered[0].R_c_w)
    assert inertial is not None and inertial.times_s[0] <= times[0] and inertial.times_s[-1] >= times[-1]
    walk = Walk(v[0], float(times[0]), inertial)
    tau = times - times[0]
    drift = np.array([walk.velocity(x) for x in times]) - v  # the bias integrated: a line through 0
    bias = (tau @ drift) / (tau @ tau)
    assert np.linalg.norm(bias) < 0.3 and np.max(np.abs(drift - np.outer(tau, bias))) < 0.005, drift
    gone = np.array([walk.displacement(x, times[0]) for x in times]) - (C - C[0])
    assert np.max(np.abs(gone - 0.5 * np.outer(tau**2, bias))) < 1e-3, gone
    assert Inertial.of_samples(samples[:3] + samples[4:], R) is None  # a frame missing: a gap, not integrated
    glide = capture_session(cam, scene, R, t, CapturePlan(pairs=1), np.random.default_rng(7),
                            hand=Hand(0.0, 1.2, bob_m=0.0, surge=0.0, sway_m=0.0))
    assert all(r.motion.accel_mps2 == (0.0, 0.0, 0.0) for r in glide)
    assert np.abs(np.concatenate([r.linear_accel_samples[:, 1:] for r in glide])).max() < 0.4


@pytest.mark.parametrize("gyro", [True, False])
def test_a_trembling_phones_captures_are_aligned_and_corrected(gyro: bool) -> None:
    """S2 held with a 10 deg/s tremor (the captures 0.1-0.3 deg apart, each turning during its readout): as
    received, the monitor refuses the fix; aligned and corrected (`correct_turns`) it is consistent and within
    0.05 cm. With the gyroscope the turns are its readings; without, they are estimated within 5 % (and 0.2 deg/s)."""
    rx, caps, rendered, lum_map, t = _s2_session(Hand(10.0), 1)
    if not gyro:
        caps = [replace(c, gyro_radps=None, gyro_samples=None) for c in caps]
        rx = ImageReceiver(rx.params)
        for c in caps:
            rx.add(c)
    obs, report = rx.observations()
    assert _checked(obs, lum_map).integrity.status != "ok"  # the premise
    rx2, obs2, _ = correct_turns(rx, caps, obs, report, lum_map, IMAGE_PARAMS)
    fix = _checked(obs2, lum_map)
    assert fix.integrity.status == "ok", fix.integrity.reason
    assert np.linalg.norm(fix.t_c_w - t) < 5e-4
    assert rx2.turns is not None and bool(rx2.turns["rates_dps"]) is not gyro
    assert obs2.pixel_sigma_px < 0.08  # the rims as still as a still camera's (the one reading held: 0.15-0.4)
    truth = {str(k): np.degrees(np.linalg.norm(r.motion.omega_radps)) for k, r in enumerate(rendered)}
    for k, rate in rx2.turns["rates_dps"].items():
        assert abs(rate - truth[k]) < 0.2 + 0.05 * truth[k], (k, rate, truth[k])


def test_a_still_phones_captures_are_left_as_they_are(monkeypatch) -> None:  # noqa: ANN001
    """No tremor: the turns estimated are not significant, nothing is run again; and with the long exposures'
    rims still with each other (`rim_spread_px`) nothing is estimated at all."""
    import arclight.positioning.turns as turns

    rx, caps, _, lum_map, _ = _s2_session(None, 2)
    obs, report = rx.observations()
    assert turns.rim_spread_px(capture_rims(rx)) < turns.STILL_RIM_PX / 5
    estimated = []
    real = turns.plausible_turns
    monkeypatch.setattr(turns, "plausible_turns", lambda *a, **k: estimated.append(1) or real(*a, **k))
    rx2, obs2, _ = correct_turns(rx, caps, obs, report, lum_map, IMAGE_PARAMS)
    assert rx2 is rx and obs2 is obs and rx.turns is None and not estimated
    est, _ = real(capture_rims(rx), obs.camera, lum_map, *_start(obs, lum_map))
    assert est is None  # estimated anyway, the turns are not significant


def _start(obs, lum_map) -> tuple:  # noqa: ANN001
    fix = _checked(obs, lum_map)
    return fix.R_c_w, fix.t_c_w


def test_a_slight_tremor_is_estimated_though_the_first_fix_is_consistent() -> None:
    """A 1 deg/s tremor: the first fix passes the monitor, but the two pairs' rims moved 1.1 px between them,
    so the turns are estimated, taken, and the fix stays within 0.05 mm of the truth."""
    from arclight.positioning.turns import STILL_RIM_PX, rim_spread_px

    rx, caps, _, lum_map, t = _s2_session(Hand(1.0), 1)
    caps = [replace(c, gyro_radps=None, gyro_samples=None) for c in caps]
    rx = ImageReceiver(rx.params)
    for c in caps:
        rx.add(c)
    obs, report = rx.observations()
    assert _checked(obs, lum_map).integrity.status == "ok" and rim_spread_px(capture_rims(rx)) > 10 * STILL_RIM_PX
    rx2, obs2, _ = correct_turns(rx, caps, obs, report, lum_map, IMAGE_PARAMS)
    assert rx2.turns is not None and rx2.turns["rates_dps"]
    assert np.linalg.norm(_checked(obs2, lum_map).t_c_w - t) < 5e-5


def _moved(lum_map, lid: str, dx_m: float):  # noqa: ANN001, ANN202 - LuminaireMap
    lum = lum_map[lid]
    moved = replace(lum, centre_m=lum.centre_m + [dx_m, 0, 0],
                    mark_m=None if lum.mark_m is None else lum.mark_m + [dx_m, 0, 0])
    return replace(lum_map, luminaires={**lum_map.luminaires, lid: moved})


@pytest.mark.parametrize("rate_dps", [0.0, 3.0])
def test_a_wrong_map_entry_is_not_taken_for_a_turn(rate_dps: float) -> None:
    """205's entry 1 cm off: the turns that would explain it (a common 30 deg/s, which the captures'
    orientations do not drift by) are refused; with all luminaires a still phone's first fix stands (205
    excluded), and a trembling phone's turns are estimated without 205, whose entry the monitor then names."""
    _, _, _, site_map, t = _s2_session(None, 3)
    wrong = _moved(site_map, "205", 0.01)
    rx, caps, _, _, _ = _s2_session(Hand(rate_dps) if rate_dps else None, 3)
    for c in caps:
        assert c.gyro_radps is None or rate_dps
    caps = [replace(c, gyro_radps=None, gyro_samples=None) for c in caps]
    rx = ImageReceiver(rx.params)
    for c in caps:
        rx.add(c)
    obs, report = rx.observations()
    rx2, obs2, _ = correct_turns(rx, caps, obs, report, wrong, IMAGE_PARAMS)
    fix = _checked(obs2, wrong)
    assert fix.integrity.status == "excluded" and fix.integrity.excluded == ("205",), fix.integrity.reason
    assert np.linalg.norm(fix.t_c_w - t) < 5e-3
    if rate_dps:
        assert rx2.turns is not None and rx2.turns["left_out_of_estimate"] == "205"
    else:
        assert rx2 is rx


@pytest.fixture(scope="module")
def turning(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("turning")
    assert cli.main(["render", "--turn", "10", "--pairs", "2", "--singles", "6", "--seed", "2", "--out", str(out)]) == 0
    return out


def test_render_turn_writes_the_gyroscope_and_locate_uses_it(turning: Path, capsys) -> None:
    """`render --turn` writes each capture's gyroscope reading beside its truth; `locate` reads it."""
    side = json.loads(next(turning.glob("*-long.json")).read_text())
    true_w = np.array(side["truth"]["motion"]["omega_radps"])
    assert np.degrees(np.linalg.norm(true_w)) > 1.0
    assert np.degrees(np.abs(np.array(side["gyro_radps"]) - true_w)).max() < 0.3
    capsys.readouterr()
    assert cli.main(["locate", *map(str, sorted(turning.glob("*.png"))), "--map", "s2", "--json"]) == 0
    fix = json.loads(capsys.readouterr().out)
    assert fix["integrity"]["status"] == "ok"
    assert fix["turns"]["rates_dps"] == {} and len(fix["turns"]["offsets_deg"]) == 2  # aligned; rates read
    assert np.linalg.norm(np.array(fix["t_c_w_m"]) - [0.9, 0.9, 1.27]) < 5e-4


def test_render_walk_writes_each_captures_own_position(tmp_path: Path) -> None:
    """`render --walk`: each sidecar's truth is its capture's own position, a frame's walk from the last (its
    velocity and acceleration there, a gait's), and the accelerometer's samples over each frame."""
    assert cli.main(["render", "--walk", "1.5", "--pairs", "0", "--singles", "2", "--out", str(tmp_path)]) == 0
    sides = [json.loads(p.read_text()) for p in sorted(tmp_path.glob("*.json"))]
    C = np.array([s["truth"]["t_c_w_m"] for s in sides])
    v = np.array([s["truth"]["motion"]["velocity_mps"] for s in sides])
    a = np.array([s["truth"]["motion"]["accel_mps2"] for s in sides])
    dt = sides[1]["t0_s"] + sides[1]["exposure_s"] / 2 - sides[0]["t0_s"] - sides[0]["exposure_s"] / 2
    mean_v = 0.5 * (v[0] + v[1]) - (a[1] - a[0]) * dt / 12  # the trapezoid's error term
    assert len(C) == 2 and abs(np.linalg.norm(v[0, :2]) - 1.5) < 0.3 and np.allclose(C[1] - C[0], mean_v * dt,
                                                                                     atol=1e-6)
    samples = [np.array(s["linear_accel_samples"]) for s in sides]
    assert abs(samples[0][0, 0] - sides[0]["t0_s"]) < 1e-8  # each frame's from its first row on, to the next's
    assert samples[0][-1, 0] < samples[1][0, 0] < sides[1]["t0_s"] + 1e-8


def test_a_sidecar_gyroscope_that_is_not_one_is_refused(turning: Path, tmp_path: Path, capsys) -> None:
    """A gyro_radps that is not three finite rates within a gyroscope's range, gyro_samples or
    linear_accel_samples that are not increasing times with finite readings in range: one line naming the
    field."""
    image = next(turning.glob("*-long.png"))
    copy = tmp_path / image.name
    copy.write_bytes(image.read_bytes())
    side = json.loads(image.with_suffix(".json").read_text())
    for bad in ([0, 0], "fast", [0, 0, float("nan")], [40.0, 0, 0], {"x": 1}):
        copy.with_suffix(".json").write_text(json.dumps({**side, "gyro_radps": bad}))
        assert cli.main(["locate", str(copy), "--map", "s2"]) == 2
        err = capsys.readouterr().err
        assert "gyro_radps: expected [wx, wy, wz] in rad/s in the camera frame" in err and len(err.splitlines()) == 1
    for bad in ([[0, 0, 0, 0]], [[0, 1, 2], [1, 1, 2]], [[1, 0, 0, 0], [0, 0, 0, 0]], "x",
                [[0, 0, 0, 0], [1, 99, 0, 0]]):
        copy.with_suffix(".json").write_text(json.dumps({**side, "gyro_samples": bad}))
        assert cli.main(["locate", str(copy), "--map", "s2"]) == 2
        err = capsys.readouterr().err
        assert "gyro_samples: expected [[t_s, wx, wy, wz], ...]" in err and len(err.splitlines()) == 1
    for bad in ([[0, 0, 0, 0]], [[0, 1, 2], [1, 1, 2]], [[1, 0, 0, 0], [0, 0, 0, 0]], "x",
                [[0, 0, 0, 0], [1, 0, 0, 200]], [[0, 0, 0, float("nan")], [1, 0, 0, 0]]):
        copy.with_suffix(".json").write_text(json.dumps({**side, "linear_accel_samples": bad}))
        assert cli.main(["locate", str(copy), "--map", "s2"]) == 2
        err = capsys.readouterr().err
        assert "linear_accel_samples: expected [[t_s, ax, ay, az], ...]" in err and len(err.splitlines()) == 1


def _blurred_disc(radius_px: float, blur_px: float, angle_rad: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A disc (body 68 DN on 8, noise 2.5 DN) box-blurred by `blur_px` along `angle_rad` as a walk blurs a long
    exposure, then by the optics (0.6 px); and its centre."""
    import cv2

    ss, size = 4, int(2 * radius_px + blur_px + 24)
    centre = np.array([size / 2 + 0.3, size / 2 - 0.2])  # in the frame's top-left corner
    ys, xs = (np.mgrid[0:size * ss, 0:size * ss] + 0.5) / ss - 0.5
    disc = ((xs - centre[0]) ** 2 + (ys - centre[1]) ** 2 <= radius_px**2).astype(np.float32)
    n = int(blur_px * ss) | 1
    kernel = np.zeros((n, n), np.float32)
    t = np.linspace(-(n - 1) / 2, (n - 1) / 2, 4 * n)
    rows, cols = (np.round(n // 2 + t * f(angle_rad)).astype(int) for f in (np.sin, np.cos))
    kernel[rows, cols] = 1
    disc = cv2.filter2D(disc, -1, kernel / kernel.sum(), borderType=cv2.BORDER_CONSTANT)
    img = np.zeros((8 * size, 8 * size), np.float32)  # a frame mostly background, as a capture's is
    img[:size, :size] = cv2.GaussianBlur(cv2.resize(disc, (size, size), interpolation=cv2.INTER_AREA), (0, 0), 0.6)
    noise = 2.5 * np.random.default_rng(seed).standard_normal(img.shape)
    return (8 + 60 * img + noise).astype(np.float32), centre


@pytest.mark.parametrize("blur_px", [0.0, 16.0])
def test_a_walks_blur_leaves_the_rim_where_the_lamp_is(blur_px: float) -> None:
    """A lamp blurred along a walk's motion (a ramp of 16 px across its edge, 1.5 m/s in S2's long exposure):
    its rim points along the motion stay on the rim (a blurred step's half level is the edge; the line fitted to
    the ramp averages its noise, and the level comes from the body clear of the blurred skirt), as a still
    lamp's do; the ramp's width is half the blur. Where the motion runs along the rim the half level is inside
    it (the blurred disc's own shape: a lamp blurred so gives no G', `MAX_PATTERN_RAMP_PX`), so those rays are
    not held to it."""
    from arclight.receiver.image.outline import rim_and_ramp
    from arclight.receiver.image.regions import find_regions

    angle = np.radians(30.0)
    along, widths = [], []
    for seed in range(6):
        img, centre = _blurred_disc(40.0, blur_px, angle, seed)
        region = find_regions(img)[0]
        rim, ramp = rim_and_ramp(img, region)
        widths.append(ramp)
        d = rim - centre
        phi = np.arctan2(d[:, 1], d[:, 0]) - angle
        on_axis = np.abs(np.cos(phi)) > np.cos(np.radians(45.0))  # within 45 deg of the motion
        along.append((np.hypot(*d.T) - 40.0)[on_axis])
    err = np.concatenate(along)
    assert abs(err.mean()) < 0.08 and np.sqrt(np.mean(err**2)) < (0.3 if blur_px else 0.1), (err.mean(), err.std())
    if blur_px:
        assert all(0.4 * blur_px < w < 0.6 * blur_px for w in widths), widths
    else:
        assert all(w <= 2.0 for w in widths), widths


def test_a_blurred_lamp_mostly_outside_the_frame_gives_no_rim() -> None:
    """A lamp blurred by a walk and cut by the frame's edge so that none of its body clear of the blur is in view:
    the level its edge would be crossed at is not seen (the skirt's median put S2's rims 3 px out), so no rim;
    with its body in view, the rim."""
    from arclight.receiver.image.outline import rim_and_ramp
    from arclight.receiver.image.regions import find_regions

    img, centre = _blurred_disc(40.0, 16.0, 0.0, 0)
    for keep_px, rim_expected in ((20, False), (70, True)):
        cut = np.ascontiguousarray(img[:, int(centre[0] + 48) - keep_px:])  # the disc's right side, the frame's edge
        region = find_regions(cut)[0]
        rim, ramp = rim_and_ramp(cut, region)
        assert ramp > 2.5 and (len(rim) > 20) == rim_expected, (keep_px, len(rim), ramp)


def test_a_lamp_blurred_by_a_walk_gives_no_strips() -> None:
    """S2 walked at 1.5 m/s: its long exposure blurs the lamps by 19 px, past what the strips' model (no motion
    blur) fits, so no strip lines (no G', no M') come from it; the same capture still gives them."""
    scene, _ = build_scene("s2", 50, None, np.random.default_rng(4))
    R, t = pose_from_args(*POSE, 0.0)
    plan = CapturePlan()
    strips = {}
    for name, motion in (("still", Motion()), ("walked", Motion(velocity_mps=(1.5, 0.0, 0.0)))):
        r = render(CAM, scene, R, t, Exposure(0.1, plan.long_exposure_s, plan.long_iso), np.random.default_rng(5),
                   motion=motion)
        rx = ImageReceiver(ReceiverParams(schedule=S2_SCHEDULE))
        rx.add(as_captures(CAM, [r])[0])
        strips[name] = [len(tr.seen_long[0][1]) for tr in rx.tracks if 0 in tr.seen_long]
    assert len(strips["walked"]) == len(strips["still"]) >= 3, strips
    assert sum(strips["still"]) >= 2 * len(strips["still"]) and not any(strips["walked"]), strips
