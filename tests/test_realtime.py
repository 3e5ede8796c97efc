"""gaitlib.apps.streaming: the local polynomial fit against exact polynomials, and the streaming
IDA against the offline chain on the real trial."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from gaitlib.apps import cli
from gaitlib.io.trial import load_trial
from gaitlib.apps.streaming import (
    StreamError,
    StreamingIDA,
    accuracy_against_offline,
    calibrated_filter_weights,
    cfp_two_plates_frame,
    local_fit_weights,
    offline_local_fit_torques,
    savitzky_golay_coefficients,
    state_from_independent_frame,
)


@pytest.mark.parametrize("lag, past", [(5, 5), (3, 9), (0, 6)])
def test_local_fit_is_exact_for_cubics(lag, past):
    """A cubic is reproduced exactly by an order-3 fit: value, ẋ and ẍ at the output
    sample, for centred and one-sided windows (the truth: the polynomial's derivatives)."""
    dt = 0.01
    c = np.array([0.3, -1.2, 4.0, 7.5])
    t = np.arange(-past, lag + 1) * dt + 0.37  # output sample at t = 0.37
    x = np.polynomial.polynomial.polyval(t, c)
    w = savitzky_golay_coefficients(lag, 3, dt, past_frames=past)
    t0 = 0.37
    truth = [np.polynomial.polynomial.polyval(t0, c),
             np.polynomial.polynomial.polyval(t0, np.polynomial.polynomial.polyder(c)),
             np.polynomial.polynomial.polyval(t0, np.polynomial.polynomial.polyder(c, 2))]
    np.testing.assert_allclose(w @ x, truth, rtol=1e-8, atol=1e-8)


def test_split_local_fit_is_exact_for_its_orders():
    """Value and ẋ from a centred cubic fit, ẍ from a longer one-sided quadratic one
    (:func:`local_fit_weights`): a cubic's value and ẋ are exact, its ẍ is not (the
    quadratic's bias), a quadratic's ẍ is exact; the lag stays the same."""
    dt, lag = 0.01, 5
    w = local_fit_weights(lag, dt, past_frames=5, order=3, acc_past_frames=8, acc_order=2)
    assert w.shape == (3, 8 + 1 + lag)
    t = np.arange(-8, lag + 1) * dt
    P = np.polynomial.polynomial
    cubic, quad = np.array([0.3, -1.2, 4.0, 7.5]), np.array([0.3, -1.2, 4.0])
    np.testing.assert_allclose(w[:2] @ P.polyval(t, cubic), [0.3, -1.2], atol=1e-9)
    assert abs(w[2] @ P.polyval(t, cubic) - 8.0) > 1e-3
    np.testing.assert_allclose(w @ P.polyval(t, quad), [0.3, -1.2, 8.0], atol=1e-8)


def _smooth_noisy_series(n: int, nz: int, dt: float) -> np.ndarray:
    """Seeded smooth random histories plus white noise (n, nz)."""
    rng = np.random.default_rng(7)
    t = np.arange(n) * dt
    freqs = rng.uniform(0.5, 3.0, size=(4, nz))
    phases = rng.uniform(0, 2 * np.pi, size=(4, nz))
    smooth = np.sin(2 * np.pi * freqs[None] * t[:, None, None] + phases[None]).sum(axis=1)
    return smooth + 0.01 * rng.normal(size=(n, nz)) + np.linspace(0, 1, n)[:, None]


def test_calibrated_filter_recovers_a_known_filter():
    """Known answer: when the reference is itself a lagged linear filter of the raw series
    that meets the exactness constraints (a different Savitzky–Golay fit per coordinate:
    order 3, 20 past frames, lag 5), the calibrated weights are that filter (to 10⁻⁴ of each
    row's largest weight)."""
    from numpy.lib.stride_tricks import sliding_window_view

    dt, lag, past = 0.01, 5, 20
    z = _smooth_noisy_series(400, 2, dt)
    truth = np.stack([savitzky_golay_coefficients(lag, 3, dt, past_frames=past),
                      local_fit_weights(lag, dt, past_frames=past, order=4, acc_past_frames=12, acc_order=3)])
    ref = [np.full_like(z, np.nan) for _ in range(3)]
    win = sliding_window_view(z, past + 1 + lag, axis=0)  # (n − W + 1, nz, W)
    for j in range(2):
        for d in range(3):
            ref[d][past:len(z) - lag, j] = win[:, j] @ truth[j, d]
    w = calibrated_filter_weights(z, ref, dt, lag_frames=lag, past_frames=past, trim_frames=3)
    assert w.shape == (2, 3, past + 1 + lag)
    rel = np.abs(w - truth).max(axis=-1) / np.abs(truth).max(axis=-1)  # per coordinate and derivative
    assert rel.max() < 1e-4, rel  # measured ≤ 2.4e-5: the 1e-9 ridge on nearly collinear windows


def test_calibrated_filter_skips_windows_with_missing_samples():
    """Frames without a measurement (NaN, e.g. a marker gap) leave out every window that
    contains them; the rest still recover the known filter."""
    from numpy.lib.stride_tricks import sliding_window_view

    dt, lag, past = 0.01, 5, 20
    z = _smooth_noisy_series(400, 1, dt)
    truth = savitzky_golay_coefficients(lag, 3, dt, past_frames=past)
    ref = [np.full_like(z, np.nan) for _ in range(3)]
    for d in range(3):
        ref[d][past:len(z) - lag, 0] = sliding_window_view(z[:, 0], past + 1 + lag) @ truth[d]
    gappy = z.copy()
    gappy[150:170] = 7.0  # wrong samples …
    gappy[150:170] = np.nan  # … that are not measured
    w = calibrated_filter_weights(gappy, ref, dt, lag_frames=lag, past_frames=past)[0]
    assert np.abs(w - truth).max() < 1e-4 * np.abs(truth).max()


def test_calibrated_filter_is_exact_on_polynomials_and_smooths():
    """Fitted to a zero-phase smoother of noisy data (a centred 41-frame quadratic fit), the
    weights still reproduce a ramp's value, a quadratic's ẋ and a cubic's ẍ exactly (the
    constraints), and their value output is closer to the smoother than the raw series is."""
    from numpy.lib.stride_tricks import sliding_window_view

    dt, lag, past = 0.01, 5, 20
    z = _smooth_noisy_series(600, 1, dt)
    sg = savitzky_golay_coefficients(20, 2, dt, past_frames=20)
    ref = [np.full_like(z, np.nan) for _ in range(3)]
    for d in range(3):
        ref[d][20:-20, 0] = sliding_window_view(z[:, 0], 41) @ sg[d]
    w = calibrated_filter_weights(z, ref, dt, lag_frames=lag, past_frames=past)[0]
    t = np.arange(-past, lag + 1) * dt + 0.2
    P = np.polynomial.polynomial
    assert w[0] @ P.polyval(t, [0.4, 2.0]) == pytest.approx(0.4 + 2.0 * 0.2, abs=1e-9)
    assert w[1] @ P.polyval(t, [0.4, 2.0, -3.0]) == pytest.approx(2.0 - 6.0 * 0.2, abs=1e-7)
    assert w[2] @ P.polyval(t, [0.4, 2.0, -3.0, 5.0]) == pytest.approx(-6.0 + 30.0 * 0.2, abs=1e-4)
    est = sliding_window_view(z[:, 0], past + 1 + lag) @ w[0]  # output frames past … n − lag − 1
    frames = np.arange(past, len(z) - lag)
    ok = np.isfinite(ref[0][frames, 0])
    err_filter = np.sqrt(np.mean((est[ok] - ref[0][frames[ok], 0]) ** 2))
    err_raw = np.sqrt(np.mean((z[frames[ok], 0] - ref[0][frames[ok], 0]) ** 2))
    assert err_filter < 0.7 * err_raw


def test_calibrated_filter_rejects_bad_input():
    z = _smooth_noisy_series(60, 2, 0.01)
    with pytest.raises(StreamError, match="at least 52 complete calibration frames"):
        calibrated_filter_weights(z, (z, z, z), 0.01, lag_frames=5, past_frames=20)
    with pytest.raises(StreamError, match="must each be"):
        calibrated_filter_weights(z, (z, z, z[:, :1]), 0.01, lag_frames=5, past_frames=5)
    with pytest.raises(StreamError, match="exact up to"):
        calibrated_filter_weights(z, (z, z, z), 0.01, lag_frames=1, past_frames=1, exact_degrees=(1, 2, 3))


def test_local_fit_rejects_bad_windows():
    with pytest.raises(StreamError, match="order ≤"):
        savitzky_golay_coefficients(1, 3, 0.01)


@pytest.fixture(scope="module")
def replay(trial, trial_ida):
    """300 frames (3 s) of the real trial streamed with the offline chain's subject model,
    so that the comparison isolates what streaming changes."""
    stream = StreamingIDA(trial_ida.subject, trial, plate_of_side=trial_ida.plate_of_side, lag_frames=5)
    return stream, stream.replay(trial, n_frames=300, progress=False)


def test_stream_has_the_stated_lag(replay):
    stream, out = replay
    assert stream.lag_s == pytest.approx(0.05)
    # the first output appears when the window (past + 1 + lag frames) is full; each is k behind
    assert out["frame"][0] == stream.window - 1 - stream.lag_frames
    assert len(out["frame"]) == 300 - (stream.window - 1)
    np.testing.assert_array_equal(np.diff(out["frame"]), 1)


def test_stream_torques_follow_the_offline_chain(replay, trial_ida):
    """Joint-torque RMSE against the offline chain on the same frames, % of each component's
    range: the sagittal (y) moments within 7 %, every component within 15 % (measured
    ≈ 2–6 % and ≤ 13 %); single supports agree far better than double supports."""
    stream, out = replay
    acc = accuracy_against_offline(out, trial_ida.torques["cfp"], trial_ida.model)
    assert len(acc) == 3 * (trial_ida.model.njoints - 2)
    assert max(v for k, v in acc.items() if k.endswith("_y")) < 7.0, acc
    assert max(acc.values()) < 15.0, acc
    assert min(acc.values()) > 0.1  # not the offline numbers themselves
    phases = set(out["phase"])
    assert {"double", "single_left", "single_right"} <= phases


def test_calibrated_stream_follows_the_offline_chain(trial, trial_ida):
    """The default stream (:meth:`StreamingIDA.from_calibration`: the filter fitted to the
    offline smoothing of the first 3 s) on 7 s of the real trial: every joint component within
    6 % of its range of the offline chain, also on the frames after the calibration window
    (measured ≤ 4.7 % over the whole trial), where the local polynomial fit of the same lag
    errs by more than twice as much; the lag stays 50 ms."""
    stream = StreamingIDA.from_calibration(trial, lag_frames=5)
    assert stream.weights.shape == (3 + 3 * (trial_ida.model.njoints - 1), 3, 26)
    assert stream.lag_s == pytest.approx(0.05)
    out = stream.replay(trial, n_frames=700, progress=False)
    after = out["t_s"] >= trial.time_s[0] + 3.0
    acc = accuracy_against_offline(out, trial_ida.torques["cfp"], trial_ida.model)
    held = accuracy_against_offline({k: v[after] for k, v in out.items()}, trial_ida.torques["cfp"], trial_ida.model)
    assert after.sum() > 350
    assert max(acc.values()) < 6.0, acc
    assert max(held.values()) < 6.0, held
    sg = StreamingIDA.from_calibration(trial, lag_frames=5, filter="local_fit")
    acc_sg = accuracy_against_offline(sg.replay(trial, n_frames=700, progress=False), trial_ida.torques["cfp"],
                                      trial_ida.model)
    assert max(acc_sg.values()) > 2 * max(acc.values())
    with pytest.raises(StreamError, match="filter must be"):
        StreamingIDA.from_calibration(trial, filter="butterworth")
    with pytest.raises(StreamError, match=r"window of 20.0 s \(2000 frames\) does not fit .* choose another window"):
        StreamingIDA.from_calibration(trial, window_s=20.0)
    with pytest.raises(StreamError, match="filter_weights must be"):
        StreamingIDA(trial_ida.subject, trial, plate_of_side=trial_ida.plate_of_side, filter_weights=np.ones((2, 9)))


def test_stream_without_a_plate_map_gives_the_same_torques(trial, trial_ida, replay):
    """With ``plate_owner="cop"`` (default) each loaded plate goes to a foot frame by frame,
    so the stream needs no plate-per-foot map (a walkway): the same torques, bit for bit, as
    with the treadmill's map; ``"plate"`` without a map is refused."""
    stream, out = replay
    free = StreamingIDA(trial_ida.subject, trial, lag_frames=5)
    assert free.plate_of_side is None
    other = free.replay(trial, n_frames=300, progress=False)
    np.testing.assert_array_equal(other["tau"], out["tau"])
    with pytest.raises(StreamError, match="needs plate_of_side"):
        StreamingIDA(trial_ida.subject, trial, plate_owner="plate")


def test_calibration_takes_a_given_plate_map_and_copes_without_one(trial):
    """``from_calibration(plate_of_side=…)`` uses the map given; when both feet are nearest to
    the same plate (two identical plates here) the stream is built without a map in ``"cop"``
    mode, and refused in ``"plate"`` mode with what to do."""
    from dataclasses import replace

    given = StreamingIDA.from_calibration(trial, plate_of_side={"left": 1, "right": 0}, filter="local_fit")
    assert given.plate_of_side == {"left": 1, "right": 0}
    same = replace(trial, plates=(trial.plates[0], trial.plates[0]))
    free = StreamingIDA.from_calibration(same, filter="local_fit")
    assert free.plate_of_side is None
    with pytest.raises(StreamError, match="pass plate_of_side, or use plate_owner='cop'"):
        StreamingIDA.from_calibration(same, filter="local_fit", plate_owner="plate")


def test_stream_rejects_bad_frames(trial, trial_ida):
    stream = StreamingIDA(trial_ida.subject, trial, plate_of_side=trial_ida.plate_of_side)
    with pytest.raises(StreamError, match=r"markers must be \(\d+, 3\)"):
        stream.push(np.zeros((3, 3)), [(np.zeros(3), np.zeros(3))] * len(trial.plates))
    with pytest.raises(StreamError, match="expected 2 plates, got 1"):
        stream.push(trial.markers_m[0], [(np.zeros(3), np.zeros(3))])
    with pytest.raises(StreamError, match="plate_of_side"):
        StreamingIDA(trial_ida.subject, trial, plate_of_side={"left": 0})


def test_stream_cli_prints_latency_and_accuracy(trial_file, capsys):
    """``gaitlib stream`` calibrates on the first 3 s, replays, and prints the numbers; the
    calibrated filter spans 20 past frames + the output + 5 (the first output after 26)."""
    assert cli.main(["stream", str(trial_file), "--fast", "--frames", "130"]) == 0
    out = capsys.readouterr().out
    assert "105 frames streamed, lag 50 ms" in out and "filter: calibrated" in out
    assert "p50" in out and "p99" in out and "ankle_r" in out


# ------------------------------------------------------------ the per-frame stages, one by one
@pytest.fixture(scope="module")
def stream(trial, trial_ida):
    return StreamingIDA(trial_ida.subject, trial, plate_of_side=trial_ida.plate_of_side, lag_frames=5)


@pytest.fixture(scope="module")
def raw_targets(trial):
    """The offline rules on the unfiltered markers of the first 120 frames (the truth for
    the compiled rules and the per-frame consistency)."""
    from dataclasses import replace

    from gaitlib.motion.markers import joint_targets

    return joint_targets(replace(trial, markers_m=trial.markers_m[:120]), filter="none")[0]


def test_compiled_rules_equal_the_offline_rules(stream, trial, raw_targets):
    """The rules compiled to float code give the joint centres and (orthonormalised) axes of
    :func:`gaitlib.motion.markers.joint_targets` (filter none), frame by frame, to rounding."""
    rules = stream.rules
    for k in range(0, 120, 7):
        points, axes = rules(trial.markers_m[k])
        np.testing.assert_allclose(points, [raw_targets.points[s][k] for s in rules.point_sources], atol=1e-12)
        np.testing.assert_allclose(axes, [raw_targets.axes[s][k] for s in rules.axes_sources], atol=1e-12)


def test_compiled_rules_reject_coincident_markers(stream, trial):
    """All markers at one point: the first unit() of a zero vector is refused, naming the frame."""
    markers = np.zeros_like(trial.markers_m[0])
    with pytest.raises(StreamError, match=r"frame 0: rule '\w+': unit\(\) of a zero-length vector"):
        stream.push(markers, [(np.zeros(3), np.zeros(3))] * len(trial.plates))
    stream.reset()


def test_missing_marker_gives_nan_targets(stream, trial, trial_ida):
    """A gap (NaN marker) makes the targets that need it NaN, the others stay finite (the
    consistency then gives them zero weight, as Eq. 4.1 offline)."""
    markers = trial.markers_m[10].copy()
    from gaitlib.protocols.protocol import resolve_protocol

    markers[trial.labels.index(resolve_protocol(trial).label_of["RHEE"])] = np.nan
    points, axes = stream.rules(markers)
    bad = [s for s, R in zip(stream.rules.axes_sources, axes) if not np.isfinite(R).all()]
    assert bad == ["RHF"] and np.isfinite(points).all()
    q, _ = stream.consistency.solve(trial_ida.consistency.q[10], points, axes, min_steps=30,
                                    step_tol=0.0)
    assert np.isfinite(q).all()


def test_frame_consistency_converges_to_the_batch_solve(stream, trial, raw_targets, trial_ida):
    """Iterated to convergence, the per-frame Gauss–Newton (world Jacobians from one
    computeJointJacobians) reaches the configuration of
    :func:`gaitlib.motion.consistency.solve_consistency` (per-target ``getFrameJacobian``); one step
    from the constant-velocity prediction stays within 2e-3 (m, rad; measured 7.6e-4, a
    fraction of the marker noise) of it."""
    from gaitlib.motion.consistency import solve_consistency

    model = trial_ida.model
    ref = solve_consistency(model, raw_targets, trial_ida.subject.targets).q
    fc = stream.consistency
    q = ref[0]
    worst_full = worst_one = 0.0
    for k in range(2, 120):
        points, axes = stream.rules(trial.markers_m[k])
        q_full, _ = fc.solve(q, points, axes, min_steps=50, step_tol=0.0)
        worst_full = max(worst_full, np.abs(pin.difference(model, q_full, ref[k])).max())
        pred = pin.integrate(model, ref[k - 1], pin.difference(model, ref[k - 2], ref[k - 1]))
        q_one, steps = fc.solve(pred, points, axes, min_steps=1, step_tol=0.05)
        assert steps == 1
        worst_one = max(worst_one, np.abs(pin.difference(model, q_one, ref[k])).max())
        q = q_full
    assert worst_full < 1e-8
    assert 1e-9 < worst_one < 2e-3  # one step is not the converged solution, but close


def test_state_from_independent_frame_matches_the_batch_formula(trial_ida):
    """The float one-frame map z, ż, z̈ → (q, v, a) equals
    :func:`gaitlib.motion.coordinates.state_from_independent` (its Ṫ by central difference, error
    O(h²)) on seeded random states."""
    from gaitlib.motion.coordinates import state_from_independent

    model = trial_ida.model
    rng = np.random.default_rng(7)
    nz = 3 + 3 * (model.njoints - 1)
    z = rng.uniform(-1.2, 1.2, (12, nz))
    zd, zdd = rng.normal(0, 2, (12, nz)), rng.normal(0, 20, (12, nz))
    Q, V, A = state_from_independent(model, z, zd, zdd)
    for k in range(12):
        q, v, a = state_from_independent_frame(model, z[k], zd[k], zdd[k])
        assert np.abs(pin.difference(model, q, Q[k])).max() < 1e-12
        np.testing.assert_allclose(v, V[k], atol=1e-12)
        np.testing.assert_allclose(a, A[k], atol=1e-6)


def test_cfp_one_frame_equals_eq_4_8_over_arrays():
    """The one-frame CFP equals :func:`gaitlib.kinetics.sharing.share_cfp_two_plates` (Eq. 4.8), and
    the two feet always add up to G̃."""
    from gaitlib.kinetics.sharing import share_cfp_two_plates
    from gaitlib.kinetics.wrench import Wrench

    rng = np.random.default_rng(3)
    point = np.zeros((1, 3))
    for t in (0.95, 1.0, 1.04, 1.12, 1.3):
        G, P1, P2 = rng.normal(0, 100, (3, 6))
        tr, ld = cfp_two_plates_frame(G, P1, P2, t, 1.0, 1.12)
        w = [Wrench(x[None, :3], x[None, 3:], point) for x in (G, P1, P2)]
        rtr, rld = share_cfp_two_plates(w[0], w[1], w[2], np.array([t]), 1.0, 1.12)
        np.testing.assert_allclose(tr, rtr.vector[0], atol=1e-12)
        np.testing.assert_allclose(ld, rld.vector[0], atol=1e-12)
        np.testing.assert_allclose(tr + ld, G, atol=1e-12)
    with pytest.raises(StreamError, match="t_t > t_h"):
        cfp_two_plates_frame(G, P1, P2, 1.0, 1.0, 1.0)


def test_stream_equals_the_offline_chain_with_the_same_filter(trial, trial_ida, replay):
    """Like with like: the offline chain with the stream's local fit in place of SSA +
    splines (:func:`offline_local_fit_torques`) differs from the stream only by what
    streaming changes (one Gauss–Newton step, causal phases, predicted toe off): every
    component within 3 % of its range (measured ≤ 1.5 %), against ≈ 5–13 % from the SSA chain."""
    stream, out = replay
    ref = offline_local_fit_torques(trial_ida, stream.weights, stream.lag_frames)
    acc = accuracy_against_offline(out, ref, trial_ida.model)
    assert max(acc.values()) < 3.0, acc
    ssa = accuracy_against_offline(out, trial_ida.torques["cfp"], trial_ida.model)
    assert max(ssa.values()) > 2 * max(acc.values())


@pytest.mark.filterwarnings("ignore:.*centre of pressure is up to")  # the synthetic plates' split G̃
def test_stream_recovers_the_torques_of_a_synthetic_walk(tmp_path, trial):
    """Known answer: an HBM2 synthetic walk (:func:`gaitlib.studies.synthetic.make_synthetic_trial`:
    smooth seeded motion, exact plates, truth torques by RNEA) streamed with the subject model
    of the measured builder, each plate carrying its own foot (the synthetic plates carry the
    split G̃, whose centre of pressure need not lie under the foot). The stream's torques
    follow the truth within 2 % of each joint's peak torque over all shared frames (measured
    ≤ 1 %: the local cubic fit's bias on the smooth motion and the single Gauss–Newton step),
    and the root residual (the wrench left at the pelvis) is zero wherever a foot is loaded."""
    from gaitlib.protocols.protocol import resolve_protocol
    from gaitlib.kinetics.pipeline import run_ida
    from gaitlib.studies.synthetic import make_synthetic_trial

    src = {lab: trial.marker(lab)[100] for lab in resolve_protocol(trial).label_of.values()}
    syn = make_synthetic_trial(tmp_path / "hbm2.c3d", "hbm2", src, mass_kg=55.3, height_m=1.72, duration_s=2.4,
                               origin_depth_m=0.04)
    walk = load_trial(syn.path)
    offline = run_ida(walk, filter="none", model="measured", methods=("cfp",))  # subject model and plate per foot
    stream = StreamingIDA(offline.subject, walk, plate_of_side=offline.plate_of_side, lag_frames=5,
                          protocol=offline.protocol, plate_owner="plate")
    out = stream.replay(walk, progress=False)
    tau = out["tau"]
    ok = np.isfinite(tau).all(axis=1)
    assert ok.sum() > 0.9 * len(tau)
    assert np.abs(tau[ok, :6]).max() < 1e-6
    truth = syn.torques_Nm[out["frame"]]
    worst = {}
    for j in range(2, syn.model.njoints):
        iv = syn.model.joints[j].idx_v
        peak = np.abs(syn.torques_Nm[:, iv:iv + 3]).max()
        worst[syn.model.names[j]] = float(np.abs(tau[ok, iv:iv + 3] - truth[ok, iv:iv + 3]).max() / peak)
    assert max(worst.values()) < 0.02, worst


@pytest.mark.filterwarnings("ignore:.*centre of pressure is up to")  # the synthetic plates' split G̃
def test_calibrated_stream_recovers_a_full_body_plug_in_gait_walk(tmp_path, fullbody_trial):
    """Known answer on another protocol and model: a Plug-in-Gait full-body synthetic walk
    (18 segments, 57 DOF, two-segment feet; 1 mm marker noise, seeded) streamed by
    :meth:`StreamingIDA.from_calibration` (subject model, plate map and filter from its first
    3 s; each plate carries its own foot: the synthetic plates carry the split G̃). Joint-torque
    RMSE against the truth, % of each joint's peak: the legs within 3 % (measured 1.7–1.9 %;
    the offline chain 0.6–0.9 %), every joint within 15 % (the wrists, whose torques are
    tiny: 10 %), and the calibrated filter beats the local cubic fit at every joint (measured
    by about 2×)."""
    from gaitlib.protocols.protocol import load_protocol
    from gaitlib.studies.synthetic import make_synthetic_trial

    label_of = load_protocol("pig_full").resolve(fullbody_trial.labels).label_of
    template = {lab: fullbody_trial.marker(lab)[100] for lab in label_of.values()}
    proc = {k: v for k, v in fullbody_trial.subject.processing.items() if k not in ("Bodymass", "Height")}
    syn = make_synthetic_trial(tmp_path / "pig.c3d", "pig_full", template, mass_kg=85.8, height_m=1.735,
                               processing=proc, duration_s=4.5, speed_m_s=0.7, origin_depth_m=0.04, noise_m=0.001,
                               seed=3)
    walk = load_trial(syn.path)

    def rmse_pct_of_peak(filt: str) -> dict[str, float]:
        stream = StreamingIDA.from_calibration(walk, window_s=3.0, filter=filt, plate_owner="plate")
        out = stream.replay(walk, progress=False)
        tau, truth = out["tau"], syn.torques_Nm[out["frame"]]
        ok = np.isfinite(tau).all(axis=1)
        assert ok.mean() > 0.95
        res = {}
        for j in range(2, syn.model.njoints):
            iv = syn.model.joints[j].idx_v
            peak = np.abs(syn.torques_Nm[:, iv:iv + 3]).max()
            res[syn.model.names[j]] = 100.0 * float(np.sqrt(np.mean((tau[ok, iv:iv + 3] - truth[ok, iv:iv + 3]) ** 2)) / peak)
        return res

    cal, sg = rmse_pct_of_peak("calibrated"), rmse_pct_of_peak("local_fit")
    assert len(cal) == 17
    legs = {k: v for k, v in cal.items() if k.split("_")[0] in ("hip", "knee", "ankle")}
    assert len(legs) == 6 and max(legs.values()) < 3.0, cal
    assert max(cal.values()) < 15.0, cal
    assert all(cal[k] < sg[k] for k in cal), (cal, sg)
