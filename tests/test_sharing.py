"""gaitlib.kinetics.sharing: wrench transport and the three double-support sharing rules."""

import numpy as np
import pytest

from gaitlib.kinetics.sharing import (
    STA_K1,
    STA_K2,
    share_cfp_one_plate,
    share_cfp_two_plates,
    share_sta,
    sta_bump_law,
    sta_decay_law,
    sta_shape_functions,
)
from gaitlib.kinetics.wrench import Wrench

N = 21
T = np.linspace(1.0, 1.2, N)


def _w(seed: int, point=None) -> Wrench:
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(N, 3)) if point is None else np.broadcast_to(point, (N, 3))
    return Wrench(rng.normal(scale=100, size=(N, 3)), rng.normal(scale=10, size=(N, 3)), np.array(p, float))


def test_moment_transport_by_hand():
    """10 N up at A = (1, 0, 0): about the origin the moment is A × F = (0, −10, 0)."""
    w = Wrench(np.array([0.0, 0.0, 10.0]), np.zeros(3), np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(w.at(np.zeros(3)).moment_Nm, [0.0, -10.0, 0.0])
    # and back again
    np.testing.assert_allclose(w.at(np.zeros(3)).at(np.array([1.0, 0.0, 0.0])).moment_Nm, 0.0, atol=1e-12)


def test_cfp_two_plates_sums_to_total_and_moves_the_residual():
    total, fp1, fp2 = _w(0, np.zeros(3)), _w(1), _w(2)
    tr, ld = share_cfp_two_plates(total, fp1, fp2, T, T[0], T[-1])
    np.testing.assert_allclose((tr + ld).vector, total.vector, atol=1e-9)
    eps = (total - fp1 - fp2).vector
    np.testing.assert_allclose(tr.vector[0] - fp1.at(np.zeros(3)).vector[0], eps[0], atol=1e-9)  # all on trailing at t_h
    np.testing.assert_allclose(ld.vector[-1] - fp2.at(np.zeros(3)).vector[-1], eps[-1], atol=1e-9)  # all on leading at t_t
    mid = N // 2
    np.testing.assert_allclose(ld.vector[mid] - fp2.at(np.zeros(3)).vector[mid], 0.5 * eps[mid], atol=1e-9)


def test_cfp_with_consistent_plates_returns_the_plates():
    fp1, fp2 = _w(3, np.zeros(3)), _w(4, np.zeros(3))
    tr, ld = share_cfp_two_plates(fp1 + fp2, fp1, fp2, T, T[0], T[-1])
    np.testing.assert_allclose(tr.vector, fp1.vector, atol=1e-9)
    np.testing.assert_allclose(ld.vector, fp2.vector, atol=1e-9)


@pytest.mark.parametrize("foot", ["trailing", "leading"])
def test_cfp_one_plate_is_consistent_and_continuous(foot):
    total, plate = _w(5, np.zeros(3)), _w(6)
    tr, ld = share_cfp_one_plate(total, plate, T, T[0], T[-1], plate_foot=foot)
    np.testing.assert_allclose((tr + ld).vector, total.vector, atol=1e-9)
    if foot == "trailing":  # continuous with the preceding single support on that foot
        np.testing.assert_allclose(tr.vector[0], total.vector[0], atol=1e-9)
        np.testing.assert_allclose(tr.vector[-1], plate.at(np.zeros(3)).vector[-1], atol=1e-9)
    else:
        np.testing.assert_allclose(ld.vector[-1], total.vector[-1], atol=1e-9)
        np.testing.assert_allclose(ld.vector[0], plate.at(np.zeros(3)).vector[0], atol=1e-9)
    with pytest.raises(ValueError, match="plate_foot"):
        share_cfp_one_plate(total, plate, T, T[0], T[-1], plate_foot="middle")


def test_sta_constants_and_shape():
    """Both laws are 1 at heel strike; the bump is 0 at toe off (k1, k2 chosen so), peaks at
    ≈ 1.47 (found by brute search, checked against the closed form k1·exp(−(t*−t_p)²/T²) − k2·t*/T);
    the decay is e⁻⁸ at toe off."""
    assert STA_K1 == pytest.approx(np.exp(4 / 9))
    assert STA_K2 == pytest.approx(0.5 * np.exp(4 / 9) * np.exp(-16 / 9))
    T = 0.1
    assert sta_bump_law(np.array([0.0]), T)[0] == pytest.approx(1.0)
    assert sta_bump_law(np.array([2 * T]), T)[0] == pytest.approx(0.0, abs=1e-12)
    assert sta_decay_law(np.array([2 * T]), T)[0] == pytest.approx(np.exp(-8.0))
    t = np.linspace(0, 2 * T, 200001)
    bump = sta_bump_law(t, T)
    assert bump.max() == pytest.approx(1.4745, abs=1e-4)
    assert np.all(np.diff(sta_decay_law(t, T)) <= 0)


def test_sta_law_assignments_ren_and_as_printed():
    """Ren et al. (2008): bump on Fx only, decay on the other five; the thesis's printed
    Eq. (4.12): the other way round."""
    t = np.array([0.0, 0.05, 0.12, 0.2])
    T = 0.1
    ren = sta_shape_functions(t, T)
    printed = sta_shape_functions(t, T, law="as_printed")
    np.testing.assert_allclose(ren[:, 0], sta_bump_law(t, T))
    np.testing.assert_allclose(ren[:, 1:], np.repeat(sta_decay_law(t, T)[:, None], 5, axis=1))
    np.testing.assert_allclose(printed[:, 0], ren[:, 1])
    np.testing.assert_allclose(printed[:, 1:], np.repeat(ren[:, :1], 5, axis=1))
    with pytest.raises(ValueError, match="STA law"):
        sta_shape_functions(t, T, law="swapped")


def test_sta_ren_keeps_a_vertical_load_positive_and_printed_does_not():
    """Static body weight W on both feet through double support: with Ren's assignment the
    trailing foot's vertical force decays monotonically from W, so the leading foot's stays in
    [0, W]; with the printed one the trailing foot carries 1.47 W and the leading foot −0.47 W."""
    W = 540.0
    total = Wrench(np.tile([0.0, 0.0, W], (N, 1)), np.zeros((N, 3)), np.zeros(3))
    com = np.zeros((N, 3))
    _, ld_ren = share_sta(total, com, T, T[0], T[-1])
    _, ld_pr = share_sta(total, com, T, T[0], T[-1], law="as_printed")
    assert ld_ren.force_N[:, 2].min() >= -1e-9 and ld_ren.force_N[:, 2].max() <= W + 1e-9
    assert ld_pr.force_N[:, 2].min() == pytest.approx(W * (1 - 1.4745), abs=0.03 * W)


def test_sta_trailing_starts_with_everything_and_sum_is_total():
    total = _w(7, np.zeros(3))
    com = np.tile([0.1, 0.1, 0.05], (N, 1))
    tr, ld = share_sta(total, com, T, T[0], T[-1])
    np.testing.assert_allclose((tr + ld).vector, total.vector, atol=1e-9)
    np.testing.assert_allclose(tr.vector[0], total.vector[0], atol=1e-9)
    at_com = tr.at(com).vector
    assert at_com[-1, 0] == pytest.approx(0.0, abs=1e-9)  # Ren: the fore–aft force (bump law) vanishes at t_t
    np.testing.assert_allclose(at_com[-1, 1:], np.exp(-8.0) * total.at(com).vector[0, 1:], atol=1e-9)
    tr_p, _ = share_sta(total, com, T, T[0], T[-1], law="as_printed")
    np.testing.assert_allclose(tr_p.at(com).vector[-1, 1:], 0.0, atol=1e-9)  # printed: components 2–6 vanish
    with pytest.raises(ValueError, match="t_t > t_h"):
        share_sta(total, com, T, 1.2, 1.0)
