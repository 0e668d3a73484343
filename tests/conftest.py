"""Shared fixtures: the seed-0 demonstrations and the model learned from them (built once per session)."""

# one BLAS thread before numpy or scipy load their OpenBLAS (this module is imported before any test
# module): the limit below reaches only the libraries loaded when the session starts, and a test file run
# on its own loads scipy's later (the ODE plant's LU then rounds with two threads)
from impact_lfd._blas import pin_env

pin_env()

import pytest  # noqa: E402

from impact_lfd.params import Params  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def _one_blas_thread():
    """One BLAS thread, as the CLI and the workers run (the ODE plant's LU rounds with the thread count)."""
    from impact_lfd._blas import limited

    with limited():
        yield


@pytest.fixture(scope="session")
def seed0_demos():
    from impact_lfd.demos import generate_demos

    return generate_demos(5, 0, Params(), progress=False)


@pytest.fixture(scope="session")
def seed0_model(seed0_demos):
    from impact_lfd.demos import task_statistics
    from impact_lfd.learning import fit_classical, learn

    m = learn(seed0_demos, Params(), provenance={"task": task_statistics(seed0_demos, Params())})
    m.classical = fit_classical(seed0_demos, Params())
    return m


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    """The sweep's content-hash cache (models, timing calibrations) in the session's temporary folder."""
    monkeypatch.setenv("IMPACT_LFD_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))


@pytest.fixture(scope="session")
def model_file(seed0_model, tmp_path_factory):
    """The seed-0 model saved once, for the tests that pass a model file to a command."""
    return seed0_model.save(tmp_path_factory.mktemp("model") / "model.npz")
