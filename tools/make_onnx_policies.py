#!/usr/bin/env python3
"""Makes the small ONNX policies in fixtures/policies/ (needs onnx and numpy, no PyTorch; seeded,
so the bytes are stable). They stand for what `torch.onnx.export` writes for a user's policy and
meet vsn's ONNX policy contract (README, "ONNX policies"):

  python3 tools/make_onnx_policies.py

fixtures/policies/gru-80x60.onnx   a recurrent policy on the reference's 80x60 observations:
                                   uint8 obs [N, 60, 80, 3] -> float, /255 -> 10x10 average pool ->
                                   Gemm 144->32, ReLU -> GRU(16) with state h_in [1, N, 16] -> h_out
                                   -> Gemm 16->3 'logits' and Gemm 16->1 'value'; input 'first'
                                   (float32 [N]) clears the state at an episode's first step.
fixtures/policies/probs-any.onnx   a stateless policy that takes any image size (dynamic H, W):
                                   mean colour -> Gemm 3->3 -> Softmax 'probs', no value.
fixtures/policies/bad-obs.onnx     the encoder layout (float32 [N, 3, 224, 224]), for the
                                   contract error.
fixtures/policies/swapped-60x80.onnx  probs-any's policy on obs [N, 80, 60, 3]: the maze's 80x60
                                   frames with H and W swapped, which `vsn eval` refuses unless
                                   --observe 60x80 asks for that size.
fixtures/policies/nan-probs.onnx   probs-any's policy whose probabilities are NaN (the square
                                   root of a negative number added to its logits), for the error
                                   that names the first failing episode and step.
"""
import sys
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OUT = Path(__file__).resolve().parent.parent / "fixtures" / "policies"


def save(graph, name):
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="vsn-fixtures")
    model.ir_version = 8
    onnx.checker.check_model(model, full_check=True)
    onnx.save(model, OUT / name)


def gru_policy(seed=0):
    rng = np.random.default_rng(seed)
    w1 = (rng.standard_normal((144, 32)) * 0.3).astype(np.float32)
    b1 = (rng.standard_normal(32) * 0.1).astype(np.float32)
    wg = (rng.standard_normal((1, 48, 32)) * 0.3).astype(np.float32)
    rg = (rng.standard_normal((1, 48, 16)) * 0.3).astype(np.float32)
    bg = (rng.standard_normal((1, 96)) * 0.1).astype(np.float32)
    wl = (rng.standard_normal((16, 3)) * 1.5).astype(np.float32)
    bl = np.array([0.0, 0.0, 0.6], np.float32)
    wv = (rng.standard_normal((16, 1)) * 0.5).astype(np.float32)
    bv = np.zeros(1, np.float32)
    inits = [numpy_helper.from_array(a, n) for a, n in [
        (w1, "w1"), (b1, "b1"), (wg, "wg"), (rg, "rg"), (bg, "bg"), (wl, "wl"), (bl, "bl"), (wv, "wv"), (bv, "bv"),
        (np.array([1.0 / 255], np.float32), "scale"), (np.array([1.0], np.float32), "one"),
        (np.array([-1, 144], np.int64), "flat"), (np.array([0, 2], np.int64), "axes02"),
        (np.array([0], np.int64), "axis0"),
    ]]
    nodes = [
        helper.make_node("Cast", ["obs"], ["f"], to=TensorProto.FLOAT),
        helper.make_node("Mul", ["f", "scale"], ["x"]),
        helper.make_node("Transpose", ["x"], ["nchw"], perm=[0, 3, 1, 2]),
        helper.make_node("AveragePool", ["nchw"], ["pooled"], kernel_shape=[10, 10], strides=[10, 10]),
        helper.make_node("Reshape", ["pooled", "flat"], ["feat"]),
        helper.make_node("Gemm", ["feat", "w1", "b1"], ["g1"]),
        helper.make_node("Relu", ["g1"], ["r1"]),
        helper.make_node("Unsqueeze", ["r1", "axis0"], ["seq"]),  # [1, N, 32]: one time step
        # The state is kept unless `first`: h = h_in * (1 - first).
        helper.make_node("Sub", ["one", "first"], ["keep"]),
        helper.make_node("Unsqueeze", ["keep", "axes02"], ["keep3"]),  # [1, N, 1]
        helper.make_node("Mul", ["h_in", "keep3"], ["h0"]),
        helper.make_node("GRU", ["seq", "wg", "rg", "bg", "", "h0"], ["", "h_out"], hidden_size=16),
        helper.make_node("Squeeze", ["h_out", "axis0"], ["h"]),
        helper.make_node("Gemm", ["h", "wl", "bl"], ["logits"]),
        helper.make_node("Gemm", ["h", "wv", "bv"], ["value"]),
    ]
    graph = helper.make_graph(
        nodes,
        "gru_policy",
        [
            helper.make_tensor_value_info("obs", TensorProto.UINT8, ["N", 60, 80, 3]),
            helper.make_tensor_value_info("first", TensorProto.FLOAT, ["N"]),
            helper.make_tensor_value_info("h_in", TensorProto.FLOAT, [1, "N", 16]),
        ],
        [
            helper.make_tensor_value_info("logits", TensorProto.FLOAT, ["N", 3]),
            helper.make_tensor_value_info("value", TensorProto.FLOAT, ["N", 1]),
            helper.make_tensor_value_info("h_out", TensorProto.FLOAT, [1, "N", 16]),
        ],
        inits,
    )
    return graph


def probs_policy(seed=1, shape=("N", "H", "W", 3), nan=False):
    rng = np.random.default_rng(seed)
    w = (rng.standard_normal((3, 3)) * 4).astype(np.float32)
    b = np.array([0.0, 0.0, 0.5], np.float32)
    nodes = [
        helper.make_node("Cast", ["obs"], ["f"], to=TensorProto.FLOAT),
        helper.make_node("ReduceMean", ["f"], ["mean"], axes=[1, 2], keepdims=0),
        helper.make_node("Mul", ["mean", "scale"], ["x"]),
        helper.make_node("Gemm", ["x", "w", "b"], ["z"]),
    ]
    inits = [
        numpy_helper.from_array(w, "w"),
        numpy_helper.from_array(b, "b"),
        numpy_helper.from_array(np.array([1.0 / 255], np.float32), "scale"),
    ]
    if nan:
        # sqrt(x - 2) is NaN for every colour in 0..1, and so is every probability.
        nodes += [
            helper.make_node("Sub", ["x", "two"], ["below"]),
            helper.make_node("Sqrt", ["below"], ["nans"]),
            helper.make_node("Add", ["z", "nans"], ["logits"]),
            helper.make_node("Softmax", ["logits"], ["probs"], axis=1),
        ]
        inits.append(numpy_helper.from_array(np.array([2.0], np.float32), "two"))
    else:
        nodes.append(helper.make_node("Softmax", ["z"], ["probs"], axis=1))
    return helper.make_graph(
        nodes,
        "probs_policy",
        [helper.make_tensor_value_info("obs", TensorProto.UINT8, list(shape))],
        [helper.make_tensor_value_info("probs", TensorProto.FLOAT, ["N", 3])],
        inits,
    )


def bad_obs_policy():
    nodes = [
        helper.make_node("ReduceMean", ["obs"], ["m"], axes=[2, 3], keepdims=0),
        helper.make_node("Softmax", ["m"], ["probs"], axis=1),
    ]
    inits = []
    return helper.make_graph(
        nodes,
        "bad_obs",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["N", 3, 224, 224])],
        [helper.make_tensor_value_info("probs", TensorProto.FLOAT, ["N", 3])],
        inits,
    )


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    save(gru_policy(), "gru-80x60.onnx")
    save(probs_policy(), "probs-any.onnx")
    save(bad_obs_policy(), "bad-obs.onnx")
    save(probs_policy(shape=("N", 80, 60, 3)), "swapped-60x80.onnx")
    save(probs_policy(nan=True), "nan-probs.onnx")
    for p in sorted(OUT.glob("*.onnx")):
        print(f"{p.relative_to(OUT.parent.parent)}  {p.stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
