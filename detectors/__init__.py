"""The learned object detector: a compact Mask R-CNN trained on the cell's own frames (docs/detector.md).

Public surface (this package imports no torch; the modules below do)::

    detectors.detection     Detection, Detector (Protocol), check_rgb
    detectors.predictor     MaskRCNNDetector.load(path).detect(rgb) -> list[Detection]
    detectors.oracle        OracleDetector (the segmentation-buffer twin), frame_detector
    detectors.model         ModelConfig, build_model, build_from_config
    detectors.coco_format   the dataset format on disk: SplitWriter, write_dataset_json, readers
    detectors.coco_dataset  CocoSegmentation (torch Dataset), collate
    detectors.transforms    (image, target) augmentations
    detectors.train         TrainConfig, train (graspdemo train)
    detectors.engine        train_one_epoch, predict, evaluate
    detectors.coco_eval     pycocotools mask AP: seen classes, class-agnostic held-out
    detectors.eval_detector evaluate_detector (graspdemo eval-detector)
    detectors.synthetic     random shapes in the dataset format: smoke tests only
    detectors.model_bench   architecture measurements (python -m detectors.model_bench)
"""

from pathlib import Path

DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "maskrcnn_cell.safetensors"
