"""ANFIS (controllers.anfis): gradients, training, checking data, files, the bad-file corpus, argument checks."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from controllers.anfis import ANFIS, ANFISFormatError
from controllers.types import ControllerConfigError


def sinc_data() -> tuple[np.ndarray, np.ndarray]:
    """Jang's two-input sinc example: z = sin(x)/x * sin(y)/y on an 11 x 11 grid over [-10, 10]^2."""
    g = np.linspace(-10.0, 10.0, 11)
    xx, yy = np.meshgrid(g, g, indexing="ij")
    X = np.column_stack([xx.ravel(), yy.ravel()])
    return X, np.sinc(X[:, 0] / np.pi) * np.sinc(X[:, 1] / np.pi)


def perturbed_model(mf_type: str, seed: int = 0) -> tuple[ANFIS, np.ndarray, np.ndarray]:
    X, y = sinc_data()
    model = ANFIS.from_data(X, [3, 4], mf_type=mf_type, y=y)
    rng = np.random.default_rng(seed)
    centers = [c + rng.normal(0.0, 0.7, c.size) for c in model.centers]
    widths = [w * rng.uniform(0.7, 1.3, w.size) for w in model.widths]
    slopes = None if model.slopes is None else [s * rng.uniform(0.7, 1.3, s.size) for s in model.slopes]
    cons = model.consequents + rng.normal(0.0, 0.05, model.consequents.shape)
    return ANFIS(centers, widths, cons, mf_type=mf_type, slopes=slopes), X, y


def flat_premise(model: ANFIS) -> np.ndarray:
    parts = [np.concatenate(model.centers), np.concatenate(model.widths)]
    if model.slopes is not None:
        parts.append(np.concatenate(model.slopes))
    return np.concatenate(parts)


def with_premise(model: ANFIS, flat: np.ndarray) -> ANFIS:
    counts = np.cumsum(model.n_mfs)[:-1]
    m = sum(model.n_mfs)
    split = lambda v: np.split(v, counts)  # noqa: E731
    slopes = None if model.slopes is None else split(flat[2 * m : 3 * m])
    return ANFIS(split(flat[:m]), split(flat[m : 2 * m]), model.consequents, mf_type=model.mf_type, slopes=slopes)


@pytest.mark.parametrize("mf_type", ["gaussian", "bell"])
def test_premise_gradient_matches_finite_differences(mf_type):
    model, X, y = perturbed_model(mf_type)
    _, grad, _ = model.sse_gradient(X, y)
    p0 = flat_premise(model)
    numeric = np.empty_like(p0)
    for k in range(p0.size):
        h = 1e-6 * max(1.0, abs(p0[k]))
        up, down = p0.copy(), p0.copy()
        up[k] += h
        down[k] -= h
        numeric[k] = (
            with_premise(model, up).sse_gradient(X, y)[0] - with_premise(model, down).sse_gradient(X, y)[0]
        ) / (2 * h)
    # centres, widths and (bell) slopes all covered
    assert grad.size == (3 if mf_type == "bell" else 2) * sum(model.n_mfs)
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-7 * np.abs(numeric).max())


def test_consequent_gradient_matches_finite_differences():
    model, X, y = perturbed_model("bell", seed=1)
    _, _, grad = model.sse_gradient(X, y)
    c0 = model.consequents
    numeric = np.empty_like(c0)
    for idx in np.ndindex(c0.shape):
        up, down = c0.copy(), c0.copy()
        up[idx] += 1e-6
        down[idx] -= 1e-6
        e_up = ANFIS(model.centers, model.widths, up, mf_type="bell", slopes=model.slopes).sse_gradient(X, y)[0]
        e_down = ANFIS(model.centers, model.widths, down, mf_type="bell", slopes=model.slopes).sse_gradient(X, y)[0]
        numeric[idx] = (e_up - e_down) / 2e-6
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-8)


def test_hybrid_training_on_jang_sinc_reaches_small_error():
    # Defaults: bell MFs placed as MATLAB genfis1, MATLAB's step rule, trust-region
    # Gauss-Newton premise direction. Measured 2.5e-6 to 3.2e-6 (the benchmark prints
    # RMSE and time); the bound leaves room for BLAS rounding along the trajectory.
    X, y = sinc_data()
    model = ANFIS.from_data(X, 4)
    history = model.fit(X, y, epochs=250)
    rmse = float(np.sqrt(np.mean((model.predict(X) - y) ** 2)))
    assert rmse == pytest.approx(history.best_rmse, rel=1e-9)
    assert rmse <= 1e-4
    assert history.train_rmse[0] > 0.05  # it learned, it did not start there
    assert model.metadata["fit"]["settings"]["direction"] == "gauss-newton"


def test_gradient_direction_restores_matlab_behaviour():
    # direction="gradient" is MATLAB's normalised-gradient step: measured 0.0069 on sinc.
    X, y = sinc_data()
    history = ANFIS.from_data(X, 4).fit(X, y, epochs=250, direction="gradient")
    assert 0.005 < history.best_rmse <= 0.008
    steps = history.step_size
    assert steps[0] == 0.01 and np.all(np.isin(np.round(steps[1:] / steps[:-1], 12), [0.9, 1.0, 1.1]))


def test_trust_region_step_is_gradient_for_small_and_gauss_newton_for_large_radius():
    from controllers.anfis.fit import _trust_region_step

    rng = np.random.default_rng(2)
    J = rng.normal(size=(50, 6)) * np.array([0.1, 0.3, 1, 3, 10, 30])
    H, g = J.T @ J, J.T @ rng.normal(size=50)
    eig = np.linalg.eigh(H)
    tiny = _trust_region_step(eig, g, 1e-12)
    np.testing.assert_allclose(np.linalg.norm(tiny), 1e-12, rtol=1e-5)
    np.testing.assert_allclose(tiny / np.linalg.norm(tiny), g / np.linalg.norm(g), atol=1e-6)
    newton = np.linalg.solve(H, g)
    np.testing.assert_allclose(_trust_region_step(eig, g, 10 * np.linalg.norm(newton)), newton, rtol=1e-6)
    mid = _trust_region_step(eig, g, 0.5 * np.linalg.norm(newton))
    np.testing.assert_allclose(np.linalg.norm(mid), 0.5 * np.linalg.norm(newton), rtol=1e-5)
    # the constrained minimiser beats the scaled gradient of the same length on the quadratic model
    model = lambda d: 0.5 * d @ H @ d - g @ d  # noqa: E731
    assert model(mid) < model(g * (np.linalg.norm(mid) / np.linalg.norm(g)))


@pytest.mark.parametrize("n_mfs", [[5], [3, 4], [2, 3, 2]])
def test_structured_gram_gives_the_plain_least_squares(n_mfs):
    """With the memberships (Kronecker-structured Gram matrix) the consequents equal those of the plain regressor."""
    from controllers.anfis.lstsq import ConsequentSolver

    rng = np.random.default_rng(4)
    X = rng.uniform(-2, 3, (200, len(n_mfs)))
    model = ANFIS.from_data(X, n_mfs)
    wbar, terms = model._normalised_strengths(X)
    y = X[:, 0] ** 2
    structured = ConsequentSolver(X, model.n_rules, 1e-10, model.n_mfs).solve(wbar, y, terms["mu"])
    plain = ConsequentSolver(X, model.n_rules, 1e-10).solve(wbar, y)
    np.testing.assert_allclose(structured, plain, rtol=1e-8, atol=1e-10)


def test_backprop_reduces_the_error():
    X, y = sinc_data()
    model = ANFIS.from_data(X, 3, y=y)
    history = model.fit(X, y, epochs=40, method="backprop")
    assert history.method == "backprop"
    assert history.best_rmse < 0.9 * history.train_rmse[0]
    assert history.best_epoch > 0


def test_checking_data_keeps_the_best_checking_epoch():
    rng = np.random.default_rng(3)
    X = rng.uniform(-1, 1, (60, 2))
    y = np.sin(3 * X[:, 0]) * X[:, 1] + rng.normal(0, 0.3, 60)  # noisy: the checking error turns up
    Xc = rng.uniform(-1, 1, (60, 2))
    yc = np.sin(3 * Xc[:, 0]) * Xc[:, 1]
    model = ANFIS.from_data(X, 4)
    history = model.fit(X, y, epochs=60, initial_step_size=0.05, X_check=Xc, y_check=yc)
    assert history.check_rmse is not None and history.check_rmse.shape == history.train_rmse.shape
    assert history.best_epoch == int(np.argmin(history.check_rmse))
    kept = float(np.sqrt(np.mean((model.predict(Xc) - yc) ** 2)))
    assert kept == pytest.approx(history.check_rmse.min(), rel=1e-9)
    assert model.metadata["fit"]["best_epoch"] == history.best_epoch


def test_error_goal_stops_training():
    X, y = sinc_data()
    history = ANFIS.from_data(X, 4).fit(X, y, epochs=250, error_goal=0.05)
    assert history.reached_goal and history.epochs_run < 250 and history.best_rmse <= 0.05


@pytest.mark.parametrize("mf_type", ["gaussian", "bell"])
def test_save_load_round_trip_gives_identical_predictions(tmp_path, mf_type):
    X, y = sinc_data()
    model = ANFIS.from_data(X, [3, 4], mf_type=mf_type, input_names=["dl", "dphi"], output_name="q")
    model.fit(X, y, epochs=5)
    path = tmp_path / "anfis.json"
    model.save(path, metadata={"note": "test"})
    loaded = ANFIS.load(path)
    np.testing.assert_array_equal(loaded.predict(X), model.predict(X))
    assert loaded.predict(X[7]) == model.predict(X[7])
    assert loaded.input_names == ("dl", "dphi") and loaded.output_name == "q"
    assert loaded.metadata["note"] == "test" and loaded.mf_type == mf_type
    assert ANFIS.from_dict(model.to_dict()).predict(X[3]) == model.predict(X[3])


def _write(tmp_path, doc) -> str:
    path = tmp_path / "bad.json"
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc), encoding="utf-8")
    return str(path)


def test_bad_files_give_format_errors_naming_the_file(tmp_path):
    good = ANFIS.from_ranges([(0, 1), (0, 1)], 2).to_dict()
    cases = {
        "not a JSON file": "{not json",
        "'format' must be": {**good, "format": "something-else"},
        "unsupported format_version": {**good, "format_version": 99},
        "consequents must have shape": {**good, "consequents": [[0.0, 0.0, 0.0]]},
        "widths[0] has 1 values": {**good, "inputs": [{**good["inputs"][0], "widths": [0.5]}, good["inputs"][1]]},
        "missing field 'consequents'": {k: v for k, v in good.items() if k != "consequents"},
        "expected a JSON object": [1, 2],
    }
    for message, doc in cases.items():
        path = _write(tmp_path, doc)
        with pytest.raises(ANFISFormatError, match=re.escape(message)) as info:
            ANFIS.load(path)
        assert path in str(info.value)
    with pytest.raises(ANFISFormatError, match="missing.json: cannot read"):
        ANFIS.load(tmp_path / "missing.json")


def test_bad_arguments_raise_value_errors():
    X, y = sinc_data()
    model = ANFIS.from_data(X, 2)
    bad_calls = [
        lambda: ANFIS([[0, 1]], [[1, 0]]),  # width 0
        lambda: ANFIS([[0, 1]], [[1]]),  # shape mismatch
        lambda: ANFIS([[0, 1]], [[1, 1]], mf_type="triangle"),
        lambda: ANFIS([[0, 1]], [[1, 1]], mf_type="gaussian", slopes=[[2, 2]]),
        lambda: ANFIS.from_ranges([(1, 0)], 2),
        lambda: ANFIS.from_data(X, 0),
        lambda: model.fit(X, y, epochs=0),
        lambda: model.fit(X, y, method="newton"),
        lambda: model.fit(X, y, direction="newton"),
        lambda: model.fit(X, y, initial_step_size=-1),
        lambda: model.fit(X, y, step_decrease=1.5),
        lambda: model.fit(X, y[:-1]),
        lambda: model.fit(X, y, X_check=X),
        lambda: model.predict(np.array([0.0, np.nan])),
        lambda: model.predict(np.zeros((3, 3))),
    ]
    for call in bad_calls:
        with pytest.raises(ValueError):
            call()


def test_batch_predict_equals_single_predicts():
    X, y = sinc_data()
    model = ANFIS.from_data(X, [3, 4], y=y)
    batch = model.predict(X)
    assert isinstance(model.predict(X[0]), float)
    np.testing.assert_allclose(batch, [model.predict(x) for x in X], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("mf_type", ["gaussian", "bell"])
def test_input_far_outside_the_training_range_gives_a_finite_output(mf_type):
    X, y = sinc_data()
    model = ANFIS.from_data(X, 4, mf_type=mf_type, y=y)
    for x in ([1e4, 0.0], [-1e6, 1e6], [1e150, -3.0]):
        out = model.predict(np.array(x))
        assert np.isfinite(out)
    assert np.all(np.isfinite(model.predict(np.array([[1e4, 0.0], [-1e6, 1e6], [1e150, -3.0]]))))


def test_least_squares_fast_path_matches_qr(monkeypatch):
    import controllers.anfis.lstsq as lstsq_module
    from controllers.anfis.lstsq import ConsequentSolver

    rng = np.random.default_rng(5)
    X = np.column_stack([rng.uniform(0, 50, 500), rng.uniform(-50, 50, 500)])
    y = 30 + 12 * np.sin(X[:, 0] / 12) * np.cos(X[:, 1] / 18)
    model = ANFIS.from_data(X, 6)
    wbar, terms = model._normalised_strengths(X)
    fits = []
    for min_rcond, used_qr in ((lstsq_module._GRAM_MIN_RCOND, 0), (2.0, 1)):  # rcond <= 1: always QR
        monkeypatch.setattr(lstsq_module, "_GRAM_MIN_RCOND", min_rcond)
        solver = ConsequentSolver(X, model.n_rules, 1e-10, model.n_mfs)
        consequents = solver.solve(wbar, y, terms["mu"])
        assert solver.used_qr == used_qr
        fits.append(ANFIS(model.centers, model.widths, consequents).predict(X))
    np.testing.assert_allclose(fits[0], fits[1], rtol=0, atol=1e-10)


@pytest.mark.parametrize("force_qr", [False, True])
def test_projected_gram_matches_the_regularised_normal_equations(monkeypatch, force_qr):
    import controllers.anfis.lstsq as lstsq_module
    from controllers.anfis.lstsq import ConsequentSolver

    if force_qr:
        monkeypatch.setattr(lstsq_module, "_GRAM_MIN_RCOND", 2.0)  # rcond <= 1: always QR
    rng = np.random.default_rng(6)
    X = rng.uniform(-1, 1, (300, 2))
    model = ANFIS.from_data(X, [3, 4])
    wbar, terms = model._normalised_strengths(X)
    ridge = 1e-3
    solver = ConsequentSolver(X, model.n_rules, ridge, model.n_mfs)
    solver.solve(wbar, np.sin(3 * X[:, 0]) + X[:, 1], terms["mu"])
    assert solver.used_qr == int(force_qr)
    a = solver._build_regressor()
    lam = ridge * float((a**2).sum()) / a.shape[1]
    J = rng.normal(size=(300, 5))
    B = a.T @ J
    expected = B.T @ np.linalg.solve(a.T @ a + lam * np.eye(a.shape[1]), B)
    np.testing.assert_allclose(solver.projected_gram(B), expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())


def test_64_rule_case_reaches_its_target():
    # The 64-rule case of benchmarks/bench_anfis.py: 2 inputs x 8 bell MFs, 2000
    # samples, 150 epochs, defaults. Measured 1.5e-5 (MATLAB's direction: 6e-4).
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0.0, 50.0, 2000), rng.uniform(-50.0, 50.0, 2000)])
    y = 13.0 + 37.0 / (1.0 + np.exp(-(X[:, 0] - 20.0) / 8.0)) * (0.6 + 0.4 * np.cos(X[:, 1] / 30.0))
    history = ANFIS.from_data(X, 8).fit(X, y, epochs=150)
    assert history.best_rmse <= 5e-5


BAD_ANFIS = Path(__file__).parent / "data" / "bad_anfis"
BAD_ANFIS_CASES = json.loads((BAD_ANFIS / "MANIFEST.json").read_text(encoding="utf-8"))


def test_bad_anfis_corpus_is_complete():
    files = {p.name for p in BAD_ANFIS.glob("*.json")} - {"MANIFEST.json"}
    assert files == set(BAD_ANFIS_CASES), "every file of the corpus needs its expected message in MANIFEST.json"


@pytest.mark.parametrize("name", sorted(BAD_ANFIS_CASES))
def test_bad_anfis_file_gives_one_line_naming_the_field(name):
    """Each file of tests/data/bad_anfis is refused at load with an ANFISFormatError naming file and field."""
    path = BAD_ANFIS / name
    with pytest.raises(ANFISFormatError, match=BAD_ANFIS_CASES[name]) as info:
        ANFIS.load(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and "\n" not in message and len(message) < 300


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_an_overflowing_output_says_so_and_not_that_the_input_is_not_finite():
    model = ANFIS.from_ranges([(0, 1), (0, 1)], 2)
    cons = np.full((model.n_rules, 3), 1e100)
    model = ANFIS(model.centers, model.widths, cons, slopes=model.slopes)
    with pytest.raises(ControllerConfigError, match=r"ANFIS output overflowed at x = \[1e\+300, 0\.0\]"):
        model.predict(np.array([1e300, 0.0]))
    with pytest.raises(ControllerConfigError, match=r"x must be finite numbers \(no NaN or inf\)"):
        model.predict(np.array([np.nan, 0.0]))
