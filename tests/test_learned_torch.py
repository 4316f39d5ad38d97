"""The learned window models (predict.learned.torch_models, torch): byte-identical for the
same seed, and on a window problem with a known nonlinear answer (backlash + first-order lag) the
Transformer recovers >= 90 % of the explainable variance and beats the linear floor."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from predict.learned.model_file import (  # noqa: E402
    WindowData,
    WindowModel,
    fit_window_model,
)
from predict.learned.window_data import (  # noqa: E402
    backlash_lag_problem,
    chrono_split,
    explained_variance,
    windows,
)

TINY = {"d_model": 16, "heads": 2, "layers": 1, "ff": 32, "mlp_hidden": (32,), "epochs": 3,
        "threads": 1}
NAMES = (("q0", "q1", "v0", "v1"), ("e0", "e1"))


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def _data(n=600, seed=0, width=8):
    f, e, clean = backlash_lag_problem(n, seed)
    X, Y, ends = windows(f, e, width, 0)
    return X, Y, clean[ends]


@pytest.mark.parametrize("kind", ["transformer", "mlp"])
def test_same_seed_same_bytes_and_predictions(kind):
    X, Y, _ = _data()
    a = fit_window_model(kind, WindowData(X, Y, *NAMES, 0), seed=3, config=TINY)
    b = fit_window_model(kind, WindowData(X, Y, *NAMES, 0), seed=3, config=TINY)
    c = fit_window_model(kind, WindowData(X, Y, *NAMES, 0), seed=4, config=TINY)
    assert a.dumps() == b.dumps()
    assert a.dumps() != c.dumps()
    pa, pb = a.predict(X), b.predict(X)
    assert pa.tobytes() == pb.tobytes()
    # the file alone (a fresh module from the saved weights) predicts the same
    r = WindowModel.loads(a.dumps())
    np.testing.assert_array_equal(r.predict(X), pa)
    assert r.training["epochs_run"] == 3 and r.config["seed"] == 3


def test_weights_that_do_not_fit_the_configuration_are_refused():
    X, Y, _ = _data()
    a = fit_window_model("mlp", WindowData(X, Y, *NAMES, 0), seed=0, config=TINY)
    d = a.to_dict()
    d["config"]["mlp_hidden"] = [16]
    with pytest.raises(ValueError, match="do not fit"):
        WindowModel.from_dict(d).predict(X[:2])


@pytest.mark.slow
def test_transformer_recovers_explainable_variance_and_beats_linear():
    X, Y, clean = _data(n=4000, width=16)
    _, _, te = chrono_split(len(X))
    ev_max = explained_variance(Y[te], clean[te])  # what the noise-free truth explains
    cfg = {"d_model": 32, "heads": 2, "layers": 1, "ff": 64, "dropout": 0.0,
           "mlp_hidden": (64, 64), "epochs": 60, "threads": 1}
    ev = {}
    for kind in ("linear", "mlp", "transformer"):
        m = fit_window_model(kind, WindowData(X, Y, *NAMES, 0), seed=0, config=cfg)
        ev[kind] = explained_variance(Y[te], m.predict(X[te])) / ev_max
    print(ev)
    assert ev["transformer"] >= 0.90, ev
    assert ev["transformer"] > ev["linear"], ev
    assert ev["mlp"] > ev["linear"], ev
