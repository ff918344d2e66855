"""The examples in the public entry points' docstrings run and print what they say."""

import doctest
import importlib

import pytest

MODULES = ["halfquad_gym.streams", "halfquad_gym.params", "halfquad_gym.metrics", "baselines"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0, result
