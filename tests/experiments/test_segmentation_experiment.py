"""The segmentation-ctr experiment in quick mode: Table 5.2's structure and the method's gain."""

import numpy as np

import continuumkit as ck
from continuumkit.sim import scenes


def test_quick_segmentation_run():
    result = ck.experiments.run("segmentation-ctr", quick=True)
    names = list(scenes.DATASETS)
    table = result.tables["Table 5.2 (mean +- sd over frames)"]
    assert [row["dataset"] for row in table] == names
    assert {"overlays", "energy"} <= set(result.figures)
    for name in names:
        m = result.metrics
        assert 0.0 <= m[f"iou_background_{name}"] < 0.1  # the colour mask alone fails
        assert m[f"iou_optimised_{name}"] > m[f"iou_unoptimised_{name}"]
    unopt = np.mean([result.metrics[f"iou_unoptimised_{n}"] for n in names])
    opt = np.mean([result.metrics[f"iou_optimised_{n}"] for n in names])
    assert opt > unopt + 0.1
    # every published value of Table 5.2 has its measured counterpart and a source
    assert sum(k.startswith("iou_") for k in result.published) == 16
    assert all(result.sources[k] == "Table 5.2" for k in result.published if k.startswith("iou_"))
    assert np.isfinite(result.metrics["time_per_frame_cold_s"])
