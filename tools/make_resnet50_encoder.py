#!/usr/bin/env python3
"""A ResNet-50-sized ONNX encoder with random weights, for `vsn bench --encoder` when no real
CLIP export is at hand (needs onnx and numpy; about 100 MB; not committed).

  python3 tools/make_resnet50_encoder.py /tmp/resnet50_random.onnx

Standard ResNet-50 (bottlenecks 3-4-6-3, widths 256..2048) on [N, 3, 224, 224], global average
pooling and a linear projection to 1024 dimensions (CLIP RN50's embedding size). The compute
is that of the real model; the numbers are meaningless.
"""
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

rng = np.random.default_rng(0)
nodes, inits = [], []
count = [0]


def name(prefix):
    count[0] += 1
    return f"{prefix}{count[0]}"


def conv(x, cin, cout, k, stride=1, relu=True):
    w = name("w")
    inits.append(numpy_helper.from_array((rng.standard_normal((cout, cin, k, k)) * np.sqrt(2 / (cin * k * k))).astype(np.float32), w))
    b = name("b")
    inits.append(numpy_helper.from_array(np.zeros(cout, np.float32), b))
    y = name("c")
    nodes.append(helper.make_node("Conv", [x, w, b], [y], kernel_shape=[k, k], strides=[stride, stride], pads=[k // 2] * 4))
    if relu:
        r = name("r")
        nodes.append(helper.make_node("Relu", [y], [r]))
        return r
    return y


def bottleneck(x, cin, width, stride):
    y = conv(x, cin, width, 1)
    y = conv(y, width, width, 3, stride)
    y = conv(y, width, width * 4, 1, relu=False)
    short = conv(x, cin, width * 4, 1, stride, relu=False) if stride != 1 or cin != width * 4 else x
    s = name("add")
    nodes.append(helper.make_node("Add", [y, short], [s]))
    r = name("r")
    nodes.append(helper.make_node("Relu", [s], [r]))
    return r


def main(out):
    x = conv("image", 3, 64, 7, 2)
    p = name("pool")
    nodes.append(helper.make_node("MaxPool", [x], [p], kernel_shape=[3, 3], strides=[2, 2], pads=[1, 1, 1, 1]))
    x, cin = p, 64
    for width, blocks, stride in [(64, 3, 1), (128, 4, 2), (256, 6, 2), (512, 3, 2)]:
        for i in range(blocks):
            x = bottleneck(x, cin, width, stride if i == 0 else 1)
            cin = width * 4
    nodes.append(helper.make_node("GlobalAveragePool", [x], ["gap"]))
    nodes.append(helper.make_node("Flatten", ["gap"], ["flat"]))
    inits.append(numpy_helper.from_array((rng.standard_normal((2048, 1024)) * 0.02).astype(np.float32), "proj"))
    nodes.append(helper.make_node("MatMul", ["flat", "proj"], ["embedding"]))
    graph = helper.make_graph(
        nodes, "resnet50_random",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, ["N", 3, 224, 224])],
        [helper.make_tensor_value_info("embedding", TensorProto.FLOAT, ["N", 1024])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, out)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "resnet50_random.onnx")
