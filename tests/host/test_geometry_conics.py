"""Conic fitting: exactness, the paper's constant-term-1 failure, fallbacks, robustness, conversions."""

import numpy as np
import pytest

from arclight.geometry.conics import (
    ConicFitError,
    Ellipse,
    conic_to_ellipse,
    ellipse_centre,
    ellipse_points,
    ellipse_to_conic,
    fit_conic,
    fit_conic_robust,
    is_ellipse,
    sampson_distance,
)

METHODS = ["auto", "algebraic", "direct", "opencv", "paper"]


def _same(c1, c2):
    c1 = c1 / np.linalg.norm(c1) * np.sign(c1[0])
    c2 = c2 / np.linalg.norm(c2) * np.sign(c2[0])
    return np.abs(c1 - c2).max()


@pytest.mark.parametrize("method", METHODS)
def test_exact_fit_on_full_ellipse(method):
    el = Ellipse(120.0, -40.0, 60.0, 25.0, 0.4)
    pts = ellipse_points(el, np.linspace(0, 2 * np.pi, 60, endpoint=False))
    c = fit_conic(pts, method)
    tol = 1e-4 if method == "opencv" else 1e-9  # cv2 works in float32
    assert _same(c, ellipse_to_conic(el)) < tol
    assert np.abs(sampson_distance(c, pts)).max() < (1e-3 if method == "opencv" else 1e-8)


def test_exact_fit_on_short_arc():
    el = Ellipse(5.0, 3.0, 40.0, 30.0, -0.3)
    pts = ellipse_points(el, np.linspace(0.2, 0.2 + np.pi / 2, 20))
    for method in ("auto", "algebraic", "direct"):
        assert _same(fit_conic(pts, method), ellipse_to_conic(el)) < 1e-7


def test_paper_form_fails_through_principal_point_and_normalised_fit_does_not():
    # an ellipse passing through the origin (the principal point): constant term f = 0
    el = Ellipse(0.0, 0.1, 0.2, 0.1, 0.0)  # passes through (0, 0)? centre (0,0.1), b=0.1 -> yes
    pts = ellipse_points(el, np.linspace(0, 2 * np.pi, 80, endpoint=False))
    assert abs(ellipse_to_conic(el)[5]) < 1e-12
    with pytest.raises(ConicFitError, match="principal point"):
        fit_conic(pts, "paper")
    assert _same(fit_conic(pts, "auto"), ellipse_to_conic(el)) < 1e-9


def test_degenerate_inputs_raise():
    with pytest.raises(ConicFitError, match="at least 5"):
        fit_conic(np.zeros((4, 2)))
    line = np.stack([np.linspace(0, 1, 20), 2 * np.linspace(0, 1, 20) + 1], 1)
    with pytest.raises(ConicFitError, match="collinear"):
        fit_conic(line)


def test_hyperbola_is_not_an_ellipse_and_auto_falls_back():
    t = np.linspace(-1.5, 1.5, 40)
    hyp = np.stack([np.cosh(t), np.sinh(t)], 1)  # x^2 - y^2 = 1
    from arclight.geometry.conics import fit_algebraic

    c = fit_algebraic(hyp)
    assert not is_ellipse(c)
    with pytest.raises(ConicFitError):
        fit_conic(hyp, "algebraic")
    assert is_ellipse(fit_conic(hyp, "auto"))  # direct fit always gives an ellipse


def test_centre_eq24_and_roundtrip():
    rng = np.random.default_rng(3)
    for _ in range(20):
        el = Ellipse(*rng.uniform(-100, 100, 2), *sorted(rng.uniform(5, 80, 2), reverse=True), rng.uniform(-3, 3))
        c = ellipse_to_conic(el)
        assert np.allclose(ellipse_centre(c), [el.x0, el.y0], atol=1e-9)
        back = conic_to_ellipse(c)
        assert np.isclose(back.a, el.a) and np.isclose(back.b, el.b)
        assert np.isclose(np.cos(2 * (back.angle_rad - el.angle_rad)), 1.0)


def test_robust_fit_rejects_outliers():
    rng = np.random.default_rng(1)
    el = Ellipse(300.0, 200.0, 50.0, 35.0, 0.7)
    pts = ellipse_points(el, rng.uniform(0, 2 * np.pi, 100)) + rng.normal(0, 0.3, (100, 2))
    out = rng.uniform(150, 450, (25, 2))
    allp = np.vstack([pts, out])
    c, inl = fit_conic_robust(allp, threshold=1.5, rng=rng)
    assert inl[:100].mean() > 0.95 and inl[100:].mean() < 0.3
    e = conic_to_ellipse(c)
    assert np.hypot(e.x0 - el.x0, e.y0 - el.y0) < 0.5
    plain = conic_to_ellipse(fit_conic(allp))
    assert np.hypot(plain.x0 - el.x0, plain.y0 - el.y0) > 1.0  # outliers do hurt the plain fit


def test_the_second_order_distance_is_exact_on_a_circle_and_close_where_an_ellipse_bends():
    """`conic_distance` (what ml.Problem and the integrity tests use): exact for a circle at any offset, where
    Sampson's first order is off by d^2 / (2 (rho + d)); at the tight end of a 40 x 8 px ellipse (radius of
    curvature 1.6 px at its ends) within 0.004 px of the true distance for offsets of half a px along the
    normal, where Sampson is up to 0.03 px off."""
    from arclight.geometry.conics import conic_distance, sampson_distance

    rho = 3.0
    circle = np.array([1.0, 0.0, 1.0, 0.0, 0.0, -rho**2])
    d = np.array([-0.5, -0.1, 0.1, 0.5])
    pts = np.stack([rho + d, np.zeros(4)], 1)
    assert np.allclose(conic_distance(circle, pts), d, atol=1e-12)
    assert np.allclose(d - sampson_distance(circle, pts), d**2 / (2 * (rho + d)), atol=1e-12)
    a, b = 40.0, 8.0
    ellipse = np.array([1 / a**2, 0.0, 1 / b**2, 0.0, 0.0, -1.0])
    ang = np.linspace(0, np.pi / 2, 50)
    normal = np.stack([np.cos(ang) / a, np.sin(ang) / b], 1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    for off in (-0.5, 0.5):  # points moved along the normal: the true distance is the offset
        pts = np.stack([a * np.cos(ang), b * np.sin(ang)], 1) + off * normal
        assert np.max(np.abs(conic_distance(ellipse, pts) - off)) < 0.004
        assert np.max(np.abs(sampson_distance(ellipse, pts) - off)) > 0.025
