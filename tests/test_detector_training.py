"""Training on a tiny synthetic dataset: weights + model card, a time budget, resume, determinism, the CLI."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors.torch import load_file

from detectors.detection import Detection
from detectors.engine import NonFiniteLossError, train_one_epoch
from detectors.predictor import MaskRCNNDetector
from detectors.synthetic import CLASSES, write_synthetic_dataset
from detectors.train import TrainConfig, train
from detectors.weights_file import MAX_WEIGHTS_BYTES, card_path
from graspdemo.cli import main

# Tests share these 2 cores with other jobs: with 2 intra-op threads and one core busy, OpenMP stalls make
# the model several times slower; one thread keeps the suite well under a minute.
torch.set_num_threads(1)

pytestmark = pytest.mark.filterwarnings("ignore:__array__ implementation:DeprecationWarning")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Run A: 2 epochs asked, a budget that stops it after 1, then resumed to 2. Run B: 2 epochs straight."""
    tmp = tmp_path_factory.mktemp("train")
    data = write_synthetic_dataset(tmp / "data", {"train": 4, "val": 1, "test": 1}, seed=2)
    common = dict(data=data, epochs=2, batch_size=2, seed=7, device="cpu", progress=False)
    a_cfg = TrainConfig(out=tmp / "a.safetensors", checkpoint_dir=tmp / "ckpt_a", max_minutes=1e-4, **common)
    partial = train(a_cfg)
    partial_card = json.loads(card_path(a_cfg.out).read_text())
    resumed = train(TrainConfig(out=tmp / "a.safetensors", checkpoint_dir=tmp / "ckpt_a", resume=True, **common))
    straight = train(TrainConfig(out=tmp / "b.safetensors", checkpoint_dir=tmp / "ckpt_b", **common))
    return {"tmp": tmp, "data": data, "partial": partial, "partial_card": partial_card, "resumed": resumed,
            "straight": straight}


def test_time_budget_stops_at_an_epoch_boundary_and_still_writes_everything(runs):
    card = runs["partial_card"]
    assert card["training"]["complete"] is False and "time budget" in card["training"]["stopped"]
    assert card["recipe"]["epochs_done"] == 1 and [h["epoch"] for h in card["training"]["history"]] == [1]
    assert (runs["tmp"] / "ckpt_a" / "last.pt").is_file()


def test_weights_and_model_card(runs):
    weights = runs["tmp"] / "b.safetensors"
    assert 0 < weights.stat().st_size <= MAX_WEIGHTS_BYTES
    card = json.loads(card_path(weights).read_text())
    assert card["classes"] == list(CLASSES) and card["input_size_hw"] == [240, 320]
    assert card["data"]["dataset"]["classes"] == list(CLASSES) and card["data"]["frames"]["train"] == 4
    for key in ("epochs", "lr", "batch_size", "optimizer", "augmentations", "schedule", "seed"):
        assert key in card["recipe"]
    for key in ("mask_ap50", "mask_ap", "agnostic_mask_ap50_heldout"):
        assert key in card["metrics"]["test"]
    assert card["training"]["complete"] is True and card["training"]["seconds"] > 0
    assert {"torch", "torchvision"} <= set(card["versions"]) and "device" in card["hardware"] and card["date"]
    losses = [h["loss"] for h in card["training"]["history"]]
    assert all(v == v and v < 1e6 for v in losses)


def test_resume_continues_the_epoch_count_and_matches_an_uninterrupted_run(runs):
    assert [h["epoch"] for h in runs["resumed"]["training"]["history"]] == [1, 2]
    assert runs["resumed"]["recipe"]["epochs_done"] == 2
    a = load_file(str(runs["tmp"] / "a.safetensors"))
    b = load_file(str(runs["tmp"] / "b.safetensors"))
    assert a.keys() == b.keys()
    for k in a:  # same seed, checkpointed RNG and schedule: the same run, to float round-off
        torch.testing.assert_close(a[k], b[k], rtol=1e-4, atol=1e-5, msg=k)


def test_trained_weights_load_into_the_predictor(runs):
    from detectors.coco_dataset import CocoSegmentation

    det = MaskRCNNDetector.load(runs["tmp"] / "b.safetensors", score_threshold=0.0)
    assert det.classes == CLASSES and det.input_size_hw == (240, 320)
    found = det.detect(CocoSegmentation(runs["data"], "test").read_rgb(0))
    assert isinstance(found, list) and all(isinstance(d, Detection) for d in found)
    for d in found:
        assert d.mask.shape == (240, 320) and d.class_name in CLASSES and CLASSES[d.label - 1] == d.class_name
    assert [d.score for d in found] == sorted((d.score for d in found), reverse=True)


def test_eval_detector_cli_prints_the_documented_keys(runs, capsys):
    weights = runs["tmp"] / "b.safetensors"
    assert main(["eval-detector", "--weights", str(weights), "--json"]) == 0  # data dir from the card
    m = json.loads(capsys.readouterr().out)
    for key in ("mask_ap50", "mask_ap", "agnostic_mask_ap50_heldout", "inference_ms_median", "frames",
                "agnostic_mask_ap50_heldout_class_scores", "objectness_mask_ap50"):
        assert key in m
    assert m["frames"] == 1 and m["inference_ms_median"] > 0 and m["agnostic_scoring"] == "objectness"


def test_train_cli_reports_bad_input_in_one_line(tmp_path, capsys):
    assert main(["train", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "w.safetensors")]) == 2
    err = capsys.readouterr().err
    assert "dataset.json not found" in err and len(err.strip().splitlines()) == 1
    assert main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "w.safetensors"), "--epochs", "0"]) == 2
    assert "epochs" in capsys.readouterr().err


def test_resume_without_a_checkpoint_says_so(runs, tmp_path):
    cfg = TrainConfig(data=runs["data"], out=tmp_path / "w.safetensors", checkpoint_dir=tmp_path / "none",
                      resume=True, progress=False, device="cpu")
    with pytest.raises(ValueError, match="no checkpoint"):
        train(cfg)


class NaNLossModel(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.w = torch.nn.Parameter(torch.ones(()))

    def forward(self, images, targets):
        return {"loss_a": self.w * 1.0, "loss_b": self.w * float("nan")}


def test_non_finite_loss_stops_the_run_loudly():
    model = NaNLossModel()
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda it: 1.0)
    loader = [([torch.zeros(3, 4, 4)], [{"boxes": torch.zeros(0, 4)}])]
    with pytest.raises(NonFiniteLossError, match=r"epoch 3, iteration 0.*loss_b"):
        train_one_epoch(model, opt, sched, loader, torch.device("cpu"), epoch=3, progress=False)
    assert float(model.w.detach()) == 1.0  # no step was taken on it


def test_init_from_weights_copies_tensors_and_grows_appended_classes(runs):
    from detectors.model import build_from_config
    from detectors.train import init_from_weights
    from detectors.weights_file import load_weights

    weights = runs["tmp"] / "b.safetensors"
    config, classes, state = load_weights(weights)
    same = build_from_config(config)
    with torch.no_grad():
        info = init_from_weights(same, classes, weights)
    assert info["grown_tensors"] == [] and len(info["sha256"]) == 64
    assert all(torch.equal(v, state[k]) for k, v in same.state_dict().items())

    grown_config = type(config).from_dict({**config.to_dict(), "num_classes": config.num_classes + 1})
    grown = build_from_config(grown_config)
    with torch.no_grad():
        info = init_from_weights(grown, (*classes, "other"), weights)
    assert "roi_heads.box_predictor.cls_score.weight" in info["grown_tensors"]
    new = grown.state_dict()
    for name, old in state.items():
        assert torch.equal(new[name][:old.shape[0]] if old.dim() else new[name], old)
    assert new["roi_heads.box_predictor.cls_score.weight"].shape[0] == config.num_classes + 1

    with pytest.raises(ValueError, match="must start with them"):
        init_from_weights(build_from_config(grown_config), ("other", *classes), weights)
