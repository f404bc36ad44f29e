"""Wang-Bovik universal image quality index: values, limits, batching and bad input."""

import cv2
import numpy as np
import pytest

from filter.vision.quality import frame_quality, uiqi, uiqi_pairs


def _textured(rng: np.random.Generator, h: int = 32, w: int = 96) -> np.ndarray:
    """Gray panels with fine grain, like a wall seen by the camera."""
    panels = np.repeat(rng.uniform(40, 210, size=-(-w // 8)), 8)[None, :w].repeat(h, axis=0)
    return np.clip(panels + rng.normal(0, 6, size=(h, w)), 0, 255)


def _direct_q(a: np.ndarray, b: np.ndarray) -> float:
    """The formula of Wang & Bovik (2002) eq. 1, with (N-1) normalisation."""
    x, y = a.ravel().astype(float), b.ravel().astype(float)
    mx, my = x.mean(), y.mean()
    vx, vy = x.var(ddof=1), y.var(ddof=1)
    cxy = ((x - mx) * (y - my)).sum() / (x.size - 1)
    return 4 * cxy * mx * my / ((vx + vy) * (mx**2 + my**2))


def test_identical_patches_give_one():
    a = _textured(np.random.default_rng(0))
    assert uiqi(a, a) == pytest.approx(1.0, abs=1e-12)


def test_matches_the_papers_formula():
    rng = np.random.default_rng(1)
    a = _textured(rng)
    b = 0.8 * a + 20 + rng.normal(0, 5, size=a.shape)
    q = _direct_q(a, b)
    assert 0.3 < q < 0.99
    assert uiqi(a, b) == pytest.approx(q, rel=1e-12)


def test_contrast_inverted_gives_zero_after_clipping():
    a = _textured(np.random.default_rng(3))
    assert _direct_q(a, 255 - a) < -0.5
    assert uiqi(a, 255 - a) == 0.0
    assert frame_quality(a, 255 - a) == 0.0
    # Signed patches of a mean other than 0: x against -x has S = L = -1, a product of +1,
    # yet is the inverted patch; each factor is floored at 0.
    centred = a - a.mean() + 5.0
    assert _direct_q(centred, -centred) == pytest.approx(1.0)
    assert uiqi(centred, -centred) == 0.0 and uiqi_pairs(centred[None], -centred[None])[0] == 0.0
    assert uiqi(centred, centred) == pytest.approx(1.0)


def test_blur_lowers_the_index_monotonically():
    a = _textured(np.random.default_rng(4)).astype(np.float32)
    scores = [uiqi(a, cv2.blur(a, (k, 1))) for k in (1, 3, 7, 15)]
    assert scores[0] == pytest.approx(1.0)
    assert all(s1 > s2 for s1, s2 in zip(scores, scores[1:]))
    assert scores[-1] < 0.9


def test_constant_patches_are_safe():
    c = np.full((4, 5), 100.0)
    with np.errstate(all="raise"):
        assert uiqi(c, c) == 1.0
        assert uiqi(np.zeros((4, 5)), np.zeros((4, 5))) == 1.0
        # Both constant, different levels: the luminance term alone, 2ab/(a^2+b^2).
        assert uiqi(c, np.full((4, 5), 50.0)) == pytest.approx(2 * 100 * 50 / (100**2 + 50**2))
        # One constant, the other structured: no shared structure.
        assert uiqi(c, _textured(np.random.default_rng(5), 4, 8)[:, :5]) == 0.0
        assert frame_quality(np.full((16, 16), 7, np.uint8), np.full((16, 16), 7, np.uint8)) == 1.0


def test_constant_float64_patch_with_roundoff_is_still_constant():
    c = np.full((8, 8), 0.1) * 3  # 0.30000000000000004 everywhere; moments carry round-off
    assert uiqi(c, c) == 1.0
    assert uiqi(np.full((16, 40), 123.456), np.full((16, 40), 123.456)) == 1.0


def test_pairs_match_the_scalar_index_and_dtype():
    rng = np.random.default_rng(6)
    a = rng.uniform(0, 255, size=(5, 6, 7)).astype(np.float32)
    b = (a + rng.normal(0, 30, size=a.shape)).astype(np.float32)
    b[2] = 255 - a[2]
    b[3] = 9.0
    q = uiqi_pairs(a, b)
    assert q.dtype == np.float64 and q.shape == (5,)
    assert np.all((q >= 0) & (q <= 1))
    np.testing.assert_allclose(q, [uiqi(x, y) for x, y in zip(a, b)], rtol=1e-12)
    assert q[2] == 0.0 and q[3] == 0.0
    assert uiqi_pairs(np.zeros((0, 6, 7)), np.zeros((0, 6, 7))).shape == (0,)


def test_frame_quality_of_a_repeated_frame_is_one():
    strip = _textured(np.random.default_rng(7)).astype(np.uint8)
    assert frame_quality(strip, strip) == pytest.approx(1.0)


def test_frame_quality_falls_as_turning_blur_grows():
    """Emulate turning: shift by s px and blur over s px along the rows, plus sensor noise."""
    rng = np.random.default_rng(8)
    world = _textured(rng, h=32, w=400).astype(np.float32)
    scores = []
    for shift in (0, 1, 2, 4, 8):
        k = max(shift, 1)
        prev = cv2.blur(world[:, 20:340], (k, 1))
        cur = cv2.blur(world[:, 20 + shift : 340 + shift], (k, 1))
        noisy = [np.clip(x + rng.normal(0, 2, x.shape), 0, 255).astype(np.uint8) for x in (prev, cur)]
        scores.append(frame_quality(*noisy))
    assert all(s1 > s2 for s1, s2 in zip(scores, scores[1:])), scores


@pytest.mark.parametrize(
    "a, b, match",
    [
        (np.zeros((2, 3, 4)), np.zeros((2, 3, 5)), "shapes differ"),
        (np.zeros((3, 4)), np.zeros((3, 4)), r"\(K, H, T\)"),
        (np.full((1, 2, 2), np.nan), np.zeros((1, 2, 2)), "NaN"),
        (np.zeros((1, 2, 2), dtype=object), np.zeros((1, 2, 2)), "numeric"),
        (np.zeros((1, 0, 2)), np.zeros((1, 0, 2)), "at least one pixel"),
    ],
)
def test_pairs_bad_input(a, b, match):
    with pytest.raises(ValueError, match=match):
        uiqi_pairs(a, b)


def test_scalar_and_frame_bad_input():
    with pytest.raises(ValueError, match="shapes differ"):
        uiqi(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="NaN"):
        frame_quality(np.zeros((4, 8)), np.full((4, 8), np.inf))
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        frame_quality(np.zeros((4, 8)), np.zeros((4, 9)))


@pytest.mark.parametrize("level", [1e160, 1e200])
def test_values_whose_moments_overflow_raise_instead_of_returning_nan(level):
    a = np.array([[[level, -level, 0.5 * level]]])
    with pytest.warns(RuntimeWarning), pytest.raises(ValueError, match="values too large"):
        uiqi_pairs(a, a)
    with pytest.warns(RuntimeWarning), pytest.raises(ValueError, match="values too large"):
        uiqi(a[0], a[0])
    assert uiqi_pairs(a / level * 1e100, a / level * 1e100)[0] == pytest.approx(1.0)  # large but representable


def test_constant_is_decided_far_below_one_gray_level():
    """A variance sum within 1e-10 of the squared levels counts as none (a 1e-3 gray level
    wobble of one pixel: still the constant, S = 1); one pixel one gray level off is
    structure (variance ~1e-4 on a 32 x 320 strip: S = 0 against the constant)."""
    c = np.full((32, 320), 200.0)
    wobble, step = c.copy(), c.copy()
    wobble[3, 7] += 1e-3
    step[3, 7] += 1.0
    assert uiqi(c, wobble) == pytest.approx(1.0, abs=1e-9)
    assert uiqi(c, step) == 0.0


def test_scalar_index_any_ndim_and_size():
    rng = np.random.default_rng(9)
    a = rng.uniform(0, 255, size=(3, 5))  # odd pixel count
    b = a + rng.normal(0, 20, size=a.shape)
    assert uiqi(a, b) == pytest.approx(_direct_q(a, b), rel=1e-12)
    assert uiqi(np.array([5.0]), np.array([5.0])) == 1.0  # a single pixel
    # Halves that differ: the index is over the whole image, not its first half.
    c = a.ravel()[:14].reshape(2, 7)
    d = c.copy()
    d[1] = 0.5 * d[1] + 60.0
    assert uiqi(c, d) == pytest.approx(_direct_q(c, d), rel=1e-12)


def test_scalar_bad_input_names_the_scalar_function():
    with pytest.raises(ValueError, match=r"^uiqi: shapes differ"):
        uiqi(np.zeros((2, 3)), np.zeros((3, 2)))  # same size, other shape
    with pytest.raises(ValueError, match=r"^uiqi: images must have at least one pixel"):
        uiqi(np.zeros(0), np.zeros(0))


@pytest.mark.parametrize(
    "a, b, match",
    [
        (np.zeros((2, 3, 4)), np.zeros((3, 4)), r"\(K, H, T\)"),  # only one not 3-D
        (np.zeros((3, 4)), np.zeros((2, 3, 4)), r"\(K, H, T\)"),
        (np.zeros((1, 2, 0)), np.zeros((1, 2, 0)), "at least one pixel"),
    ],
)
def test_pairs_bad_input_either_side(a, b, match):
    with pytest.raises(ValueError, match=match):
        uiqi_pairs(a, b)


@pytest.mark.parametrize("shape", [(320,), (2, 32, 320)])
def test_frame_quality_refuses_anything_but_two_dimensional_strips(shape) -> None:
    a = np.zeros(shape, dtype=np.uint8)
    with pytest.raises(ValueError, match=r"frame_quality expects two equal \(H, W\) strips"):
        frame_quality(a, a)
