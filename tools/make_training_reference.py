"""Write tests/data/training_reference.json: trainings on a fixed seed, run on one tree's code.

The reference was made once from the release before the speed work of issue #25 (commit
ef1b5b3: the per-operation torch loop, before the lean loop, the one-thread setting and
the traced inference module), so that tests/test_training_reference.py holds today's
training and prediction to it:

    git worktree add --detach /tmp/ref ef1b5b3
    PYTHONPATH=/tmp/ref python tools/make_training_reference.py tests/data/training_reference.json

(the metro code comes from PYTHONPATH). Per model kind: the per-epoch training and
validation losses, the validation MAE the training reports, and every 50th prediction
along a test run, mm and deg.
"""

from __future__ import annotations

import json
import sys

import numpy as np

KINDS = ("cnn-gru", "gru", "recommended")
EPOCHS = 20


def corpus():
    """Three training runs (10, 30, 50 mm sines, 2 cycles) and a 40 mm test run, fixed seeds."""
    from metro.studies import simulate_run

    rng = np.random.default_rng(7)
    runs = [simulate_run(f"sine_{a:g}", "sine", a, False, rng, cycles=2) for a in (10.0, 30.0, 50.0)]
    test = simulate_run("sine_40", "sine", 40.0, False, np.random.default_rng(8), cycles=2)
    return runs, test


def trained(kind: str, runs):
    from metro.models import ModelConfig, train

    config = ModelConfig.for_kind(kind, epochs=EPOCHS, lr_decay_epoch=int(0.8 * EPOCHS), device="cpu")
    return train(runs, config, seed=3)


def record(predictor, test) -> dict:
    history = predictor.history
    return {"train_loss": [float(v) for v in history.train_loss],
            "validation_loss": [float(v) for v in history.validation_loss],
            "validation_mae_mm_deg": {k: float(v) for k, v in history.validation_mae_mm_deg.items()},
            "prediction_every_50th": predictor.predict(test.time_s, test.commanded)[::50].tolist()}


def main(path: str) -> None:
    runs, test = corpus()
    reference = {kind: record(trained(kind, runs), test) for kind in KINDS}
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(reference, handle, indent=1)
    print(f"wrote {path}")


if __name__ == "__main__":
    main(sys.argv[1])
