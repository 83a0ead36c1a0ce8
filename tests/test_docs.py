"""The docstring examples run (Gymnasium-style docstrings are the spec, so they must be true)."""

import doctest

import pushenv.env


def test_env_docstring_examples_run():
    result = doctest.testmod(pushenv.env)
    assert result.attempted > 0 and result.failed == 0
