"""Writes the small ONNX files of tests/bad/models/: models that break stemmark's model
contract in one way each, and one tiny model that keeps it (for fast tests of the loader).

    python scripts/make_bad_models.py tests/bad/models

Needs the `onnx` package (the training package's test extras). The files are committed; rerun
this only to change them.
"""

import sys
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper


def conv_model(in_channels, out_channels, *, in_shape, out_shape, stride=1, outputs=1, meta=True,
               sigmoid=True, bias=0.0, downsample="2", int64=False):
    rng = np.random.default_rng(0)
    weight = rng.normal(0, 0.1, (out_channels, in_channels, 3, 3)).astype(np.float32)
    bias = np.full(out_channels, bias, np.float32)
    nodes = [
        helper.make_node("Conv", ["input", "w", "b"], ["pre"], pads=[1, 1, 1, 1],
                         strides=[stride, stride]),
        helper.make_node("Sigmoid" if sigmoid else "Identity", ["pre"],
                         ["prob" if int64 else "likelihood"]),
    ]
    if int64:
        nodes.append(helper.make_node("Cast", ["prob"], ["likelihood"], to=TensorProto.INT64))
    out_type = TensorProto.INT64 if int64 else TensorProto.FLOAT
    outs = [helper.make_tensor_value_info("likelihood", out_type, out_shape)]
    if outputs == 2:
        nodes.append(helper.make_node("Identity", ["pre"], ["logits"]))
        outs.append(helper.make_tensor_value_info("logits", TensorProto.FLOAT, out_shape))
    graph = helper.make_graph(
        nodes, "bad", [helper.make_tensor_value_info("input", TensorProto.FLOAT, in_shape)], outs,
        initializer=[numpy_helper.from_array(weight, "w"), numpy_helper.from_array(bias, "b")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    if meta:
        helper.set_model_props(model, {
            "stemmark.contract": "1", "stemmark.stride": "1", "stemmark.downsample": downsample,
            "stemmark.sigma_px": "17", "stemmark.channels": "R,G,B,NIR",
            "stemmark.description": "a one-layer test model"})
    onnx.checker.check_model(model)
    return model.SerializeToString()


def huge_intermediate_model():
    """The input broadcast to 2^34 copies, then averaged back: a valid model whose intermediate
    tensor needs 2^34 × 4 × H × W float32s (256 TB on the contract's 32×32 trial input, beyond
    a 64-bit process's address space), so no machine can allocate it, overcommit or not."""
    copies = 1 << 34
    weight = np.full((1, 4, 3, 3), 0.01, np.float32)
    nodes = [
        helper.make_node("Shape", ["input"], ["in_shape"]),
        helper.make_node("Slice", ["in_shape", "one", "four"], ["chw"]),
        helper.make_node("Concat", ["copies", "chw"], ["big_shape"], axis=0),
        helper.make_node("Expand", ["input", "big_shape"], ["big"]),
        helper.make_node("ReduceMean", ["big", "axes"], ["mean"], keepdims=1),
        helper.make_node("Conv", ["mean", "w", "b"], ["pre"], pads=[1, 1, 1, 1]),
        helper.make_node("Sigmoid", ["pre"], ["likelihood"]),
    ]
    ints = lambda name, values: numpy_helper.from_array(np.array(values, np.int64), name)
    graph = helper.make_graph(
        nodes, "huge", [helper.make_tensor_value_info("input", TensorProto.FLOAT,
                                                      ["N", 4, "H", "W"])],
        [helper.make_tensor_value_info("likelihood", TensorProto.FLOAT, ["N", 1, "H", "W"])],
        initializer=[numpy_helper.from_array(weight, "w"),
                     numpy_helper.from_array(np.zeros(1, np.float32), "b"),
                     ints("one", [1]), ints("four", [4]), ints("copies", [copies]),
                     ints("axes", [0])])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 8
    helper.set_model_props(model, {
        "stemmark.contract": "1", "stemmark.stride": "1", "stemmark.downsample": "2",
        "stemmark.sigma_px": "17", "stemmark.channels": "R,G,B,NIR",
        "stemmark.description": "a model whose intermediate tensor no machine can hold"})
    onnx.checker.check_model(model)
    return model.SerializeToString()


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    dyn = lambda c: ["N", c, "H", "W"]
    files = {
        "tiny_valid.onnx": conv_model(4, 1, in_shape=dyn(4), out_shape=dyn(1)),
        "three_channels.onnx": conv_model(3, 1, in_shape=dyn(3), out_shape=dyn(1)),
        "fixed_size.onnx": conv_model(4, 1, in_shape=[1, 4, 64, 64], out_shape=[1, 1, 64, 64]),
        "two_outputs.onnx": conv_model(4, 1, in_shape=dyn(4), out_shape=dyn(1), outputs=2),
        "two_output_channels.onnx": conv_model(4, 2, in_shape=dyn(4), out_shape=dyn(2)),
        "half_size_output.onnx": conv_model(4, 1, in_shape=dyn(4), out_shape=["N", 1, "h", "w"],
                                            stride=2),
        # No sigmoid, and a bias that puts every output below 0: scores that are no likelihood.
        "no_sigmoid.onnx": conv_model(4, 1, in_shape=dyn(4), out_shape=dyn(1), sigmoid=False,
                                      bias=-2.0),
        # Downsampling by 1024: no frame of a field camera is that large.
        "downsample_1024.onnx": conv_model(4, 1, in_shape=dyn(4), out_shape=dyn(1),
                                           downsample="1024"),
        # Integer output: no likelihood.
        "int64_output.onnx": conv_model(4, 1, in_shape=dyn(4), out_shape=dyn(1), int64=True),
        "huge_intermediate.onnx": huge_intermediate_model(),
        "not_onnx.onnx": b"This is a text file with an .onnx name, not a model.\n",
        "empty.onnx": b"",
    }
    files["truncated.onnx"] = files["tiny_valid.onnx"][: len(files["tiny_valid.onnx"]) // 2]
    for name, data in files.items():
        (out / name).write_bytes(data)
        print(f"{name}: {len(data)} bytes")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "tests/bad/models"))
