"""States x(t) = (k(t); z(t)) and their sliding-window stack (Algorithm 1, steps 1-6)."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.data.demo import Demonstration, DemoSet
from tscdl_bayes.errors import InputError
from tscdl_bayes.states import (
    ColumnScaler,
    StateSpace,
    build_states,
    stack_windows,
    window_basis,
    window_offsets,
)



def _block(win, offset: int) -> np.ndarray:
    """The columns of the stacked windows holding x(t + offset)."""
    j = int(np.flatnonzero(win.offsets == offset)[0])
    return win.X[:, j * win.dim : (j + 1) * win.dim]

def _demos(lengths=(7, 5), n_vis=3, offset=10.0, seed=0) -> DemoSet:
    """Demos with 2 kinematic columns (x, y) and ``n_vis`` features; demo i is shifted by ``i * offset``."""
    rng = np.random.default_rng(seed)
    out = []
    for i, T in enumerate(lengths):
        kin = rng.normal(size=(T, 2)) * [1.0, 100.0] + i * offset
        feat = rng.normal(size=(T, n_vis)) * 0.01 - i * offset if n_vis else None
        out.append(Demonstration(id=f"d{i}", kinematics=kin, columns=("x", "y"), features=feat))
    return DemoSet(out)


# -- build_states -----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "modality, dim, n_kin, n_vis, columns",
    [
        ("K", 2, 2, 0, ["x", "y"]),
        ("Z", 3, 0, 3, ["z1", "z2", "z3"]),
        ("K+Z", 5, 2, 3, ["x", "y", "z1", "z2", "z3"]),
    ],
)
def test_build_states_dims_and_columns(modality, dim, n_kin, n_vis, columns):
    demos = _demos()
    space = build_states(demos, modality)
    assert space.modality == modality and space.ids == ["d0", "d1"]
    assert (space.dim, space.n_kin, space.n_vis, space.columns) == (dim, n_kin, n_vis, columns)
    assert [x.shape for x in space.states] == [(7, dim), (5, dim)]
    assert space.lengths.tolist() == [7, 5]
    assert space.kin == slice(0, n_kin) and space.vis == slice(n_kin, n_kin + n_vis)


def test_kinematic_part_first_then_visual():
    demos = _demos()
    space = build_states(demos, "K+Z", standardize=False)
    np.testing.assert_array_equal(space.states[1][:, space.kin], demos[1].kinematics)
    np.testing.assert_array_equal(space.states[1][:, space.vis], demos[1].features)


def test_standardisation_is_pooled_over_demos():
    demos = _demos(offset=10.0)
    space = build_states(demos, "K+Z")
    pooled = np.vstack(space.states)
    np.testing.assert_allclose(pooled.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(pooled.std(axis=0), 1.0, atol=1e-12)
    # not per demo: the demos are shifted apart in x and in every feature, so each demo's own mean stays away
    # from zero there (per-demo standardisation would centre each demo)
    for x in space.states:
        assert np.all(np.abs(x.mean(axis=0)[[0, 2, 3, 4]]) > 0.5)
    # mean/scale are what was applied
    raw = np.hstack([demos[0].kinematics, demos[0].features])
    np.testing.assert_allclose(space.states[0], (raw - space.mean) / space.scale)


def test_without_standardisation_states_are_raw():
    demos = _demos()
    space = build_states(demos, "K", standardize=False)
    np.testing.assert_array_equal(space.states[0], demos[0].kinematics)
    np.testing.assert_array_equal(space.mean, 0.0)
    np.testing.assert_array_equal(space.scale, 1.0)


def test_constant_column_stays_finite():
    kin = [np.column_stack([np.arange(6.0), np.full(6, 3.0)]), np.column_stack([np.arange(6.0) + 2, np.full(6, 3.0)])]
    demos = DemoSet([Demonstration(id=f"c{i}", kinematics=k, columns=("x", "c")) for i, k in enumerate(kin)])
    space = build_states(demos, "K")
    for x in space.states:
        assert np.all(np.isfinite(x))
        np.testing.assert_array_equal(x[:, 1], 0.0)
    assert space.scale[1] == 1.0


def test_require_names_demos_without_kinematics():
    demos = DemoSet([
        Demonstration(id="with_k", kinematics=np.zeros((5, 2)), columns=("x", "y"), features=np.ones((5, 2))),
        Demonstration(id="video_only", features=np.ones((5, 2))),
    ])
    with pytest.raises(InputError, match="video_only") as exc:
        build_states(demos, "K")
    assert "with_k" not in str(exc.value) and "kinematics" in str(exc.value)
    with pytest.raises(InputError, match="video_only"):
        build_states(demos, "K+Z")
    assert build_states(demos, "Z").dim == 2  # every demo has features


def test_require_names_demos_without_features():
    demos = DemoSet([
        Demonstration(id="has_z", kinematics=np.zeros((5, 2)), columns=("x", "y"), features=np.ones((5, 2))),
        Demonstration(id="no_z", kinematics=np.zeros((5, 2)), columns=("x", "y")),
    ])
    with pytest.raises(InputError, match="no_z") as exc:
        build_states(demos, "Z")
    assert "has_z" not in str(exc.value) and "features" in str(exc.value)
    with pytest.raises(InputError, match="no_z"):
        build_states(demos, "K+Z")


def test_unknown_modality():
    with pytest.raises(InputError, match="modality"):
        build_states(_demos(), "KZ")


# -- windows -----------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "window, mode, expected",
    [
        (3, "centred", [1, 0, -1]),  # the paper: (x(t+1), x(t), x(t-1))
        (3, "centered", [1, 0, -1]),
        (2, "centred", [1, 0]),
        (4, "centred", [2, 1, 0, -1]),
        (5, "centred", [2, 1, 0, -1, -2]),
        (1, "centred", [0]),
        (3, "forward", [0, 1, 2]),  # the original code
        (1, "forward", [0]),
    ],
)
def test_window_offsets(window, mode, expected):
    assert window_offsets(window, mode).tolist() == expected


def test_window_offsets_errors():
    with pytest.raises(InputError, match="window"):
        window_offsets(0)
    with pytest.raises(InputError, match="sideways"):
        window_offsets(3, "sideways")


@pytest.mark.parametrize("window, mode", [(3, "centred"), (2, "centred"), (4, "centred"), (3, "forward")])
def test_stack_windows_never_crosses_demos(window, mode):
    demos = _demos(lengths=(7, 5, 9))
    space = build_states(demos, "K+Z")
    win = stack_windows(space, window, mode)
    offsets = window_offsets(window, mode)
    lo, hi = -offsets.min(), offsets.max()
    assert win.X.shape == (sum(T - window + 1 for T in (7, 5, 9)), window * space.dim)
    assert win.dim == space.dim and win.offsets.tolist() == offsets.tolist()
    for i, T in enumerate((7, 5, 9)):
        rows = win.rows(i)
        assert len(rows) == T - window + 1
        assert np.all(np.diff(rows) == 1)  # consecutive, in time order
        assert win.t[rows].tolist() == list(range(lo, T - hi))
    # every block of every row is that row's own demo at t + offset
    for o in offsets:
        expected = np.array([space.states[i][t + o] for i, t in zip(win.demo, win.t)])
        np.testing.assert_array_equal(_block(win, int(o)), expected)


def test_stack_windows_centred_layout():
    """Row t of the paper's window is (x(t+1), x(t), x(t-1)), in that column order."""
    x = np.arange(10.0).reshape(5, 2)
    space = StateSpace([x], ["a"], "K", 2, 0, ["p", "q"], np.zeros(2), np.ones(2))
    win = stack_windows(space, 3)
    assert win.t.tolist() == [1, 2, 3]
    np.testing.assert_array_equal(win.X[0], np.concatenate([x[2], x[1], x[0]]))
    np.testing.assert_array_equal(win.X[-1], np.concatenate([x[4], x[3], x[2]]))


def test_stack_windows_demo_too_short_is_named():
    space = StateSpace([np.zeros((6, 1)), np.zeros((3, 1))], ["long", "short"], "K", 1, 0, ["x"], np.zeros(1),
                       np.ones(1))
    with pytest.raises(InputError, match="short") as exc:
        stack_windows(space, 5)
    assert "3 frames" in str(exc.value)


def test_window_basis_difference_centred():
    """(x(t), x(t) - x(t-1), x(t+1) - x(t)): the state, then its step-to-step changes in time order."""
    demos = _demos(lengths=(8, 6))
    space = build_states(demos, "K+Z")
    win = stack_windows(space, 3)
    B = window_basis(win, "difference")
    d = space.dim
    assert B.shape == win.X.shape
    xt, xn, xp = _block(win, 0), _block(win, 1), _block(win, -1)
    np.testing.assert_allclose(B[:, :d], xt)
    np.testing.assert_allclose(B[:, d : 2 * d], xt - xp)
    np.testing.assert_allclose(B[:, 2 * d :], xn - xt)
    # and against the states directly, per row
    for r in (0, 5, len(B) - 1):
        i, t = win.demo[r], win.t[r]
        x = space.states[i]
        np.testing.assert_allclose(B[r], np.concatenate([x[t], x[t] - x[t - 1], x[t + 1] - x[t]]))


def test_window_basis_difference_forward_and_raw():
    x = np.array([[0.0], [1.0], [4.0], [9.0], [16.0]])
    space = StateSpace([x], ["a"], "K", 1, 0, ["x"], np.zeros(1), np.ones(1))
    win = stack_windows(space, 3, "forward")  # (x(t), x(t+1), x(t+2))
    np.testing.assert_array_equal(window_basis(win, "raw"), win.X)
    np.testing.assert_array_equal(window_basis(win, "difference"), [[0, 1, 3], [1, 3, 5], [4, 5, 7]])
    with pytest.raises(InputError, match="basis"):
        window_basis(win, "pca")


def test_window_basis_is_invertible():
    """The difference basis loses nothing: the stacked window can be rebuilt from it."""
    space = build_states(_demos(), "K")
    win = stack_windows(space, 3)
    B = window_basis(win)
    d = space.dim
    xt = B[:, :d]
    np.testing.assert_allclose(np.hstack([xt + B[:, 2 * d :], xt, xt - B[:, d : 2 * d]]), win.X)


# -- scaling -----------------------------------------------------------------------------------------------------------
def test_column_scaler():
    X = np.array([[1.0, 5.0, 0.0], [3.0, 5.0, 2.0], [5.0, 5.0, 4.0]])
    sc = ColumnScaler.fit(X)
    np.testing.assert_allclose(sc.mean, [3.0, 5.0, 2.0])
    np.testing.assert_allclose(sc.scale, [np.sqrt(8 / 3), 1.0, np.sqrt(8 / 3)])
    Z = sc.transform(X)
    assert np.all(np.isfinite(Z))
    np.testing.assert_allclose(Z.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_array_equal(Z[:, 1], 0.0)
    # new data uses the fitted statistics, not its own
    np.testing.assert_allclose(sc.transform(np.array([[3.0, 6.0, 2.0]])), [[0.0, 1.0, 0.0]])


def test_transform_reproduces_the_standardisation_on_new_demos():
    fit_demos = _demos(lengths=(7, 5), seed=0)
    space = build_states(fit_demos, "K+Z")
    # the fitted demos map to exactly their states
    again = space.transform(fit_demos)
    for a, b in zip(again.states, space.states):
        np.testing.assert_allclose(a, b)
    # new demos map with the fit's mean and scale (not re-standardised on their own)
    new = _demos(lengths=(6,), seed=5, offset=0.0)
    out = space.transform(new)
    raw = np.hstack([new[0].kinematics, new[0].features])
    np.testing.assert_allclose(out.states[0], (raw - space.mean) / space.scale)
    assert out.ids == ["d0"] and out.modality == "K+Z" and out.columns == space.columns
    assert not np.allclose(out.states[0].mean(axis=0), 0.0, atol=0.05)


def test_transform_rejects_a_different_state_width():
    space = build_states(_demos(n_vis=3), "K+Z")
    with pytest.raises(InputError, match="5 dimensions"):
        space.transform(_demos(n_vis=2))
