"""One thread rule for every baseline (``baselines.threads``)."""

from __future__ import annotations

import pytest

from baselines import threads
from builder.errors import ConfigError


def test_torch_threads_takes_the_variable_then_the_model_at_most_the_cores(monkeypatch):
    monkeypatch.setattr(threads, "cpu_cores", lambda: 2)
    monkeypatch.delenv(threads.ENV, raising=False)
    assert threads.torch_threads(None) == 2 and threads.torch_threads(0) == 2
    assert threads.torch_threads(1) == 1
    assert threads.torch_threads(8) == 2  # more threads than cores only contend
    monkeypatch.setenv(threads.ENV, "1")
    assert threads.torch_threads(2) == 1
    monkeypatch.setenv(threads.ENV, "16")
    assert threads.torch_threads(1) == 2
    for bad in ("two", "0", "-1"):
        monkeypatch.setenv(threads.ENV, bad)
        with pytest.raises(ConfigError, match=f"ASSEMBLY2D_TORCH_THREADS='{bad}'"):
            threads.torch_threads(2)


def test_every_torch_baseline_follows_the_rule(monkeypatch):
    from baselines.assemblerl2d import settings_for
    from baselines.assemblerl2d import threads_of as a_threads
    from baselines.viewmatch.baseline import Settings
    from baselines.viewmatch.baseline import threads_of as v_threads

    monkeypatch.setattr(threads, "cpu_cores", lambda: 2)
    monkeypatch.setenv(threads.ENV, "1")
    assert v_threads(Settings()) == 1
    assert a_threads(settings_for("cpu")) == 1
