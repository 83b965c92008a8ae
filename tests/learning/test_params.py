"""get_params / set_params / clone on the learning estimators (scikit-learn's protocol)."""

import numpy as np
import pytest
import sklearn.base

from continuumkit.learning import OSGPR, SGPR, DPMeans, OGPoE
from continuumkit.params import Estimator, clone

ESTIMATORS = [
    OGPoE(num_inducing=8, cluster_size=1.5, forgetting=0.9),
    OSGPR(num_inducing=7, forgetting=0.8, max_iter=20),
    SGPR(num_inducing=6, lengthscale_bound=3.0),
    DPMeans(0.7, max_clusters=4),
]


@pytest.mark.parametrize("est", ESTIMATORS, ids=lambda e: type(e).__name__)
@pytest.mark.parametrize("cloner", [clone, sklearn.base.clone], ids=["ours", "sklearn"])
def test_clone_copies_parameters_not_state(est, cloner):
    c = cloner(est)
    assert type(c) is type(est) and c is not est
    assert c.get_params() == est.get_params()
    assert repr(c) == repr(est)


def test_set_params_round_trip_and_unknown_name():
    m = OGPoE()
    assert m.set_params(num_inducing=12, cluster_size=0.5) is m
    assert m.get_params()["num_inducing"] == 12 and m.cluster_size == 0.5
    with pytest.raises(ValueError, match="not a parameter of OGPoE"):
        m.set_params(inducing=3)


def test_clone_of_a_fitted_model_is_unfitted_and_refits_identically():
    x = np.linspace(-3, 3, 60)[:, None]
    y = np.sin(x[:, 0])
    a = OSGPR(num_inducing=6, max_iter=30).partial_fit(x[:30], y[:30]).partial_fit(x[30:], y[30:])
    b = clone(a)
    assert not hasattr(b, "state_")
    b.partial_fit(x[:30], y[:30]).partial_fit(x[30:], y[30:])
    np.testing.assert_array_equal(a.predict(x), b.predict(x))


def test_nested_parameters_and_explicit_constructors():
    class Inner(Estimator):
        def __init__(self, a=1):
            self.a = a

    class Outer(Estimator):
        def __init__(self, inner=None, b=2):
            self.inner = inner
            self.b = b

    o = Outer(Inner(3))
    assert o.get_params()["inner__a"] == 3
    o.set_params(inner__a=5, b=4)
    assert o.inner.a == 5 and o.b == 4
    assert clone(o).inner is not o.inner

    class Loose(Estimator):
        def __init__(self, *args, **kwargs):
            pass

    with pytest.raises(TypeError, match="explicitly"):
        Loose().get_params()
