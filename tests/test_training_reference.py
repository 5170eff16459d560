"""Training and prediction on a fixed seed equal the release before the speed work (issue #25).

tests/data/training_reference.json was made by tools/make_training_reference.py on the tree
of commit ef1b5b3 (per-operation torch loop; no lean loop, no one-thread setting, no traced
inference module).  On the development machine today's code reproduces it bit for bit; the
tolerances allow for another CPU's float32 kernels (rtol 1e-5 on the losses, 1e-6 mm / deg
on the predictions).  The recommended model's loss history is not compared: since ef1b5b3
its residual network is checked at 20 % of the epochs and its training stops there when it
has not beaten the regression base (it is dropped, as it was then, so the predictions agree);
nor are the validation MAEs, which ef1b5b3 averaged over mm and deg and today's code gives
per group.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = json.loads((ROOT / "tests" / "data" / "training_reference.json").read_text(encoding="utf-8"))


def _maker():
    spec = importlib.util.spec_from_file_location("make_training_reference",
                                                  ROOT / "tools" / "make_training_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def corpus():
    return _maker().corpus()


@pytest.mark.parametrize("kind", ["cnn-gru", "gru", "recommended"])
def test_training_on_a_fixed_seed_gives_the_previous_release_model(kind, corpus):
    maker = _maker()
    runs, test = corpus
    now = maker.record(maker.trained(kind, runs), test)
    then = REFERENCE[kind]
    np.testing.assert_allclose(now["prediction_every_50th"], then["prediction_every_50th"], rtol=0, atol=1e-6)
    if kind != "recommended":
        assert len(now["train_loss"]) == len(then["train_loss"]) == maker.EPOCHS
        np.testing.assert_allclose(now["train_loss"], then["train_loss"], rtol=1e-5)
        np.testing.assert_allclose(now["validation_loss"], then["validation_loss"], rtol=1e-5)
