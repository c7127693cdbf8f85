"""``stripescan train``: a quick run writes a model and its card; bad options exit 2."""

from __future__ import annotations

import json

import pytest

from stripescan import cli


def test_train_quick_writes_model_and_card(monkeypatch, tmp_path, capsys) -> None:
    pytest.importorskip("torch")
    monkeypatch.setattr(cli, "COMMANDS", {"train": cli.COMMANDS["train"]})
    assert cli.main(["train", "--quick", "--out", str(tmp_path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["quick"] is True and summary["training"]["epochs"] == 3
    assert len(summary["verification"]) == 6
    from stripescan.stripe import read_model

    assert read_model(tmp_path / "bpnn.npz").W.shape == (13, 31)
    card = (tmp_path / "MODEL_CARD.md").read_text()
    assert "--quick" in card and "theta_w = 25 px" in card
    assert cli.main(["train", "--epochs", "0", "--out", str(tmp_path)]) == 2
