"""The shared figure helpers write the files the experiments and the CLI quote."""

from helpers import PNG

from rrr3jax.viz.plotting import save_loss_histories


def test_save_loss_histories_writes_a_png(tmp_path):
    histories = {
        "adam": [dict(iteration=i, evaluations=i, loss=1.0 / (1 + i)) for i in range(5)],
        "lbfgs": [dict(iteration=i, evaluations=3 * i, loss=0.5**i) for i in range(3)],
    }
    path = tmp_path / "loss_history.png"
    save_loss_histories(path, histories, x="evaluations", xlabel="evaluations")
    assert path.read_bytes().startswith(PNG)
